"""The foundation on the real Matterport3D data in ../shared/data."""

import json

import numpy as np
import pytest

from soonav.datasets.fao import fao_episodes, item_to_json, read_fao, write_fao
from soonav.datasets.r2r import read_r2r
from soonav.evaluation.metrics import aggregate, r2r_score


def test_all_90_graphs_load(real_graphs):
    graphs = real_graphs.load_all()
    assert len(graphs) == 90
    assert sum(len(g) for g in graphs.values()) == 10567
    assert sum(g.num_edges for g in graphs.values()) == 21468


@pytest.mark.parametrize("split", ["train", "val_seen", "val_unseen", "test"])
def test_r2r_paths_follow_edges(real_data, real_graphs, split):
    episodes = read_r2r(real_data / "R2R" / f"R2R_{split}.json")
    for ep in episodes:
        g = real_graphs.get(ep.scan)
        assert all(g.is_edge(a, b) for a, b in zip(ep.path[:-1], ep.path[1:], strict=False)), ep.episode_id


def test_r2r_val_unseen_lengths_match_distance_fields(real_data, real_graphs):
    raw = json.loads((real_data / "R2R" / "R2R_val_unseen.json").read_text())
    for it in raw:
        assert real_graphs.get(it["scan"]).path_length(it["path"]) == pytest.approx(it["distance"], abs=0.01)


def test_soon_test_file_loads_and_round_trips(real_data, tmp_path):
    src = real_data / "SOON" / "test.json"
    items = read_fao(src)
    episodes = fao_episodes(items)
    assert len(items) == 845 and len(episodes) == 8450
    assert len({it.scan for it in items}) == 14
    assert all(len(it.paths) == 10 and len(it.instructions) == 1 for it in items)
    write_fao(items, tmp_path / "test.json", flat_instructions=True)
    assert json.loads((tmp_path / "test.json").read_text()) == json.loads(src.read_text())
    assert [item_to_json(it, flat_instructions=True) for it in read_fao(tmp_path / "test.json")] == json.loads(
        src.read_text()
    )


def _poses(real_data, scan):
    raw = json.loads((real_data / "mp3d" / "connectivity" / f"{scan}_connectivity.json").read_text())
    return {r["image_id"]: np.array(r["pose"])[[3, 7, 11]] for r in raw}


def test_r2r_ground_truth_scores_perfectly_and_a_shift_scores_as_computed_by_hand(real_data, real_graphs):
    episodes = read_r2r(real_data / "R2R" / "R2R_val_unseen.json")
    scores = [r2r_score(real_graphs.get(e.scan), e, e.path) for e in episodes]
    perfect = aggregate(scores)
    assert perfect["SR"] == 1.0 and perfect["NE"] == 0.0
    # 8 of the 783 R2R paths are not shortest paths of the MP3D graph (they avoid a long edge), so
    # the official SPL of the ground truth is just below 1; every other path scores SPL = 1 exactly
    longer = {s.item_id.rpartition("_")[0] for s in scores if s.trajectory_length > s.shortest_length + 1e-9}
    assert len(longer) == 8
    assert all(s.spl == 1.0 for s in scores if s.item_id.rpartition("_")[0] not in longer)
    assert perfect["SPL"] == pytest.approx(np.mean([s.shortest_length / s.trajectory_length for s in scores]))
    # stop one viewpoint short: NE is the Euclidean length of the last edge (from raw poses)
    shifted = aggregate(r2r_score(real_graphs.get(e.scan), e, e.path[:-1]) for e in episodes)
    last_edge, spl = [], []
    for e in episodes:
        pose = _poses(real_data, e.scan)
        hops = [float(np.linalg.norm(pose[b] - pose[a])) for a, b in zip(e.path[:-1], e.path[1:], strict=False)]
        last_edge.append(hops[-1])
        shortest = real_graphs.get(e.scan).distance(e.start, e.goal)
        spl.append((hops[-1] < 3.0) * shortest / max(shortest, sum(hops[:-1]), 0.01))
    last_edge = np.array(last_edge)
    assert shifted["NE"] == pytest.approx(last_edge.mean())
    assert shifted["SR"] == pytest.approx(np.mean(last_edge < 3.0))
    assert shifted["SPL"] == pytest.approx(np.mean(spl))
    assert shifted["SR"] < 1.0
