"""Reading Matterport3D ``connectivity/<scan>_connectivity.json`` navigation graphs."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from scipy.sparse import csr_matrix

from soonav.errors import DataError
from soonav.io import read_json
from soonav.scenes.graph import NavGraph


def connectivity_file(root: str | os.PathLike, scan: str) -> Path:
    """Path of a scan's connectivity file inside a ``connectivity/`` folder."""
    return Path(root) / f"{scan}_connectivity.json"


def parse_connectivity(scan: str, items: list, file: str = "<memory>") -> NavGraph:
    """Build a NavGraph from the parsed list of a connectivity file."""
    if not isinstance(items, list) or not items:
        raise DataError("expected a non-empty JSON list of viewpoints", file=file)
    try:
        included = np.array([bool(it["included"]) for it in items])
        poses = np.array([it["pose"] for it in items], dtype=np.float64)
        unobstructed = np.array([it["unobstructed"] for it in items], dtype=bool)
        ids = [it["image_id"] for it in items]
    except KeyError as exc:
        bad = next(k for k, it in enumerate(items) if exc.args[0] not in it)
        raise DataError("missing", file=file, item=bad, field=exc.args[0]) from None
    except (TypeError, ValueError) as exc:
        raise DataError(f"malformed viewpoint record ({exc})", file=file) from None
    n_all = len(items)
    if poses.shape != (n_all, 16):
        raise DataError("each pose must hold 16 numbers", file=file, field="pose")
    if unobstructed.shape != (n_all, n_all):
        raise DataError(f"must be {n_all} x {n_all} booleans", file=file, field="unobstructed")
    keep = np.flatnonzero(included)
    positions = poses[keep][:, [3, 7, 11]]
    links = unobstructed[np.ix_(keep, keep)]
    links = links | links.T
    np.fill_diagonal(links, False)
    rows, cols = np.nonzero(links)
    weights = np.linalg.norm(positions[rows] - positions[cols], axis=1)
    adjacency = csr_matrix((weights, (rows, cols)), shape=(len(keep), len(keep)))
    return NavGraph(scan, tuple(ids[k] for k in keep), positions, adjacency)


def load_connectivity(path: str | os.PathLike, scan: str | None = None) -> NavGraph:
    """Read one ``<scan>_connectivity.json`` file."""
    path = Path(path)
    scan = scan or path.name.removesuffix("_connectivity.json")
    return parse_connectivity(scan, read_json(path), file=str(path))


class GraphStore:
    """Lazily loads and caches the NavGraph of each scan in a ``connectivity/`` folder."""

    def __init__(self, root: str | os.PathLike):
        self.root = Path(root)
        if not self.root.is_dir():
            raise DataError("connectivity folder not found", file=str(self.root))
        self._graphs: dict[str, NavGraph] = {}

    def scans(self) -> list[str]:
        """Scans listed in ``scans.txt``, or every connectivity file when it is absent."""
        listing = self.root / "scans.txt"
        if listing.exists():
            return [s.strip() for s in listing.read_text().split() if s.strip()]
        return sorted(p.name.removesuffix("_connectivity.json") for p in self.root.glob("*_connectivity.json"))

    def __contains__(self, scan: object) -> bool:
        return scan in self._graphs or connectivity_file(self.root, str(scan)).exists()

    def get(self, scan: str) -> NavGraph:
        """The scan's graph, loaded on first use."""
        graph = self._graphs.get(scan)
        if graph is None:
            path = connectivity_file(self.root, scan)
            if not path.exists():
                raise DataError(f"scan '{scan}' has no connectivity file", file=str(path))
            graph = self._graphs[scan] = load_connectivity(path, scan)
        return graph

    __getitem__ = get

    def load_all(self) -> dict[str, NavGraph]:
        """Load every scan and return them by name."""
        return {scan: self.get(scan) for scan in self.scans()}
