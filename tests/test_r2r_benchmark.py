"""R2R as a benchmark: the official SOON metrics on converted items equal the R2R metrics."""

import numpy as np
import pytest

from soonav.datasets.build import build_r2r, r2r_items
from soonav.datasets.fao import fao_episodes
from soonav.datasets.r2r import read_r2r
from soonav.evaluation.metrics import r2r_score, soon_score
from soonav.evaluation.trajectory import Trajectory


def test_soon_metrics_on_r2r_items_equal_r2r_metrics(real_data, real_graphs):
    items = r2r_items(real_data / "R2R" / "R2R_val_unseen.json")
    episodes = read_r2r(real_data / "R2R" / "R2R_val_unseen.json")
    assert len(fao_episodes(items)) == len(episodes) == 2349
    by_id = {it.instr_id: it for it in items}
    rng = np.random.default_rng(0)
    for ep in episodes[:300]:
        g = real_graphs.get(ep.scan)
        # a random walk from the start, 0-6 hops
        path = [ep.start]
        for _ in range(int(rng.integers(0, 7))):
            path.append(str(rng.choice(g.neighbors(path[-1]))))
        expected = r2r_score(g, ep, path)
        got = soon_score(g, by_id[ep.item_id], Trajectory(ep.item_id, tuple(path)))
        for field in ("nav_error", "oracle_error", "trajectory_length", "success", "oracle_success", "spl"):
            assert getattr(got, field) == pytest.approx(getattr(expected, field)), (ep.episode_id, field)


def test_r2r_benchmark_splits(real_data):
    result = build_r2r(real_data)
    assert set(result.splits) == {"train", "val_seen", "val_unseen"}
    assert result.manifest["counts"]["val_unseen"] == {"items": 783, "episodes": 2349}
    ep = fao_episodes(result.splits["val_unseen"])[0]
    assert ep.heading == pytest.approx(4.055) and ep.target_viewpoints == {ep.goal}
