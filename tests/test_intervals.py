"""The bootstrap over objects against cases whose answer is known."""

from __future__ import annotations

import numpy as np
import pytest

from soonav.evaluation.intervals import bootstrap_ci, paired_difference_ci, paired_difference_ci_runs


def test_an_interval_covers_the_mean_and_shrinks_with_more_objects() -> None:
    rng = np.random.default_rng(0)
    few = {k: list(rng.random(5) < 0.3) for k in range(10)}
    many = {k: list(rng.random(5) < 0.3) for k in range(400)}
    lo_f, hi_f = bootstrap_ci(few)
    lo_m, hi_m = bootstrap_ci(many)
    mean_m = np.mean([v for vs in many.values() for v in vs])
    assert lo_m <= mean_m <= hi_m and (hi_m - lo_m) < (hi_f - lo_f)
    assert 0.25 < lo_m and hi_m < 0.35


def test_objects_are_resampled_whole() -> None:
    # two objects, one always solved, one never: the episode count per object must not matter
    values = {"easy": [1.0] * 100, "hard": [0.0]}
    lo, hi = bootstrap_ci(values, resamples=4000)
    assert lo == 0.0 and hi == 1.0  # resampling objects can draw "hard" twice or "easy" twice


def test_a_paired_difference_is_separated_only_when_it_should_be() -> None:
    rng = np.random.default_rng(1)
    base = {k: list((rng.random(4) < 0.3).astype(float)) for k in range(300)}
    better = {k: [min(1.0, v + (rng.random() < 0.3)) for v in vs] for k, vs in base.items()}
    same = {k: list(vs) for k, vs in base.items()}
    assert paired_difference_ci(better, base)["separated"]
    tie = paired_difference_ci(same, base)
    assert tie["difference"] == 0.0 and not tie["separated"]
    assert paired_difference_ci({}, base)["objects"] == 0


def test_resampling_seeds_holds_the_runs_spread_that_objects_alone_miss() -> None:
    """Runs of one config that differ by a per-run offset (training noise): the objects-only interval of the pooled
    difference is far narrower than that noise; resampling the runs as well covers it and does not separate a gap
    inside it. With one run a side the runs' interval is the objects' one; a gap well beyond the spread separates;
    one model scored two ways (``paired_runs``) keeps the objects' precision."""
    rng = np.random.default_rng(2)
    truth = {k: rng.random() for k in range(300)}  # each object's difficulty

    def run(offset: float) -> dict[int, list[float]]:
        return {k: list((rng.random(4) < np.clip(p + offset, 0, 1)).astype(float)) for k, p in truth.items()}

    noise = (-0.06, 0.0, 0.06)
    a = [run(o - 0.02) for o in noise]  # the same config as b, 2 points lower on average: inside the runs' spread
    b = [run(o) for o in noise[::-1]]
    pool = lambda runs: {k: [v for r in runs for v in r[k]] for k in truth}  # noqa: E731
    objects_only = paired_difference_ci(pool(a), pool(b))
    with_runs = paired_difference_ci_runs(a, b)
    assert abs(with_runs["difference"] - objects_only["difference"]) < 1e-12 and with_runs["runs"] == [3, 3]
    width = lambda d: d["ci95"][1] - d["ci95"][0]  # noqa: E731
    assert width(with_runs) > 2 * width(objects_only) and not with_runs["separated"]
    one = paired_difference_ci_runs([a[0]], [b[0]])
    assert one["ci95"] == paired_difference_ci(a[0], b[0])["ci95"]
    far = paired_difference_ci_runs([run(o + 0.3) for o in noise], b)
    assert far["separated"] and far["difference"] > 0.2
    # one model scored two ways (an evaluation-only option): paired runs cancel the noise both sides share
    shifted = [{k: [min(1.0, v + 0.1) for v in vs] for k, vs in r.items()} for r in b]
    paired = paired_difference_ci_runs(shifted, b, paired_runs=True)
    assert paired["separated"] and width(paired) < width(paired_difference_ci_runs(shifted, b))


def test_drawing_houses_first_holds_the_spread_between_houses() -> None:
    """Two houses of many objects each, one solved everywhere and one nowhere: resampling objects alone gives a
    narrow interval around 0.5, drawing the houses first can draw either house twice ([0, 1]); a gain in one house
    only is separated over objects but not over houses. With one house the two bootstraps are the same."""
    from soonav.evaluation.intervals import house_of, paired_difference_ci_houses  # noqa: PLC0415

    values = {("easy", k): [1.0, 1.0] for k in range(60)} | {("hard", k): [0.0, 0.0] for k in range(60)}
    lo, hi = bootstrap_ci(values)
    assert 0.35 < lo < 0.5 < hi < 0.65
    assert bootstrap_ci(values, group_of=house_of) == (0.0, 1.0)
    rng = np.random.default_rng(3)
    base = {("a", k): list((rng.random(3) < 0.3).astype(float)) for k in range(80)}
    base |= {("b", k): list((rng.random(3) < 0.3).astype(float)) for k in range(80)}
    gained = {k: [1.0] * len(vs) if k[0] == "a" else list(vs) for k, vs in base.items()}
    d = paired_difference_ci_houses(gained, base)
    assert d["separated"] and not d["separated_houses"] and d["ci95_houses"][0] <= 0.0
    assert d["ci95_houses"][1] > d["ci95"][1]  # a resample that draws house a twice gains more than any object draw
    runs = paired_difference_ci_runs([gained], [base], group_of=house_of)  # one run a side: the same draws
    assert runs["ci95"] == d["ci95_houses"] and not runs["separated"]
    one = {k: vs for k, vs in base.items() if k[0] == "a"}  # house a alone
    assert bootstrap_ci(one, group_of=house_of) == bootstrap_ci(one)
    # a report's keys carry the data seed: houses of different generated benchmarks are different houses
    assert house_of((0, "scan", "7")) == (0, "scan") != house_of((1, "scan", "7"))
    with pytest.raises(ValueError, match="object key"):
        house_of("7")
