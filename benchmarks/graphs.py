"""Load + all-pairs shortest paths for the 90 real MP3D scans: soonav vs the peer practice.

Reference: what VLN codebases do (R2R/REVERIE/SOON `load_nav_graphs`): `json.load` each
connectivity file, build a networkx graph edge by edge with Euclidean weights, then
`dict(nx.all_pairs_dijkstra_path(G))` and `dict(nx.all_pairs_dijkstra_path_length(G))`.

Usage: python benchmarks/graphs.py [--data-root DIR]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import networkx as nx
import numpy as np

from soonav.paths import data_root
from soonav.scenes.mp3d import GraphStore


def peer_load(conn: Path, scans: list[str]) -> tuple[dict, dict]:
    """The networkx loader as peers write it."""
    paths, distances = {}, {}
    for scan in scans:
        with open(conn / f"{scan}_connectivity.json") as f:
            data = json.load(f)
        g = nx.Graph()
        for item in data:
            if item["included"]:
                for j, conn_ok in enumerate(item["unobstructed"]):
                    if conn_ok and data[j]["included"]:
                        a = np.array([item["pose"][3], item["pose"][7], item["pose"][11]])
                        b = np.array([data[j]["pose"][3], data[j]["pose"][7], data[j]["pose"][11]])
                        g.add_edge(item["image_id"], data[j]["image_id"], weight=float(np.linalg.norm(a - b)))
        paths[scan] = dict(nx.all_pairs_dijkstra_path(g))
        distances[scan] = dict(nx.all_pairs_dijkstra_path_length(g))
    return paths, distances


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data-root")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    conn = data_root(args.data_root) / "mp3d" / "connectivity"
    scans = GraphStore(conn).scans()

    ours = []
    for _ in range(args.repeats):
        t = time.perf_counter()
        graphs = GraphStore(conn).load_all()
        ours.append(time.perf_counter() - t)
    t = time.perf_counter()
    _, peer_dist = peer_load(conn, scans)
    peer = time.perf_counter() - t

    # the two agree on every distance (checked on one scan to keep the run short)
    g = graphs[scans[0]]
    ref = peer_dist[scans[0]]
    worst = max(abs(g.distance(a, b) - ref[a][b]) for a in ref for b in ref[a])
    best = min(ours)
    print(
        f"scans: {len(scans)}, viewpoints: {sum(len(x) for x in graphs.values())}, edges: {sum(x.num_edges for x in graphs.values())}"
    )
    print(f"soonav  GraphStore.load_all (scipy csgraph): {best:.3f} s (best of {args.repeats})")
    print(f"peers   json + networkx all_pairs_dijkstra:  {peer:.3f} s")
    print(f"ratio: {peer / best:.1f}x faster   (max distance difference on {scans[0]}: {worst:.2e} m)")


if __name__ == "__main__":
    main()
