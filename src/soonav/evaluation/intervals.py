"""Uncertainty of a table cell: a bootstrap over objects (an object's episodes resampled together).

Episodes of one object share its difficulty, so they are not independent draws: the unit
resampled is the object (every start, instruction group and seed of it at once). Differences
between two agents are paired: both are resampled with the same objects.

A difference between two configs trained with several seeds also carries the training's own noise: two runs
that differ in next to nothing (one training label in hundreds) end several SR points apart, and resampling objects alone
cannot see that. :func:`paired_difference_ci_runs` resamples the seeds (runs) of each side as well as the objects.
"""

from __future__ import annotations

from collections.abc import Hashable, Mapping, Sequence

import numpy as np

#: Resamples of a bootstrap; 95% percentile intervals.
RESAMPLES = 2000
LEVEL = 0.95


def _sums(values: Mapping[Hashable, Sequence[float]], keys: Sequence[Hashable]) -> tuple[np.ndarray, np.ndarray]:
    sums = np.array([float(np.sum(values.get(k, ()))) for k in keys])
    counts = np.array([len(values.get(k, ())) for k in keys], dtype=float)
    return sums, counts


def _draws(n: int, resamples: int, seed: int) -> np.ndarray:
    """``[resamples, n]`` counts: how often each object is drawn in each resample."""
    rng = np.random.default_rng(seed)
    picks = rng.integers(0, n, size=(resamples, n))
    return np.stack([np.bincount(row, minlength=n) for row in picks]).astype(float)


def bootstrap_ci(
    values: Mapping[Hashable, Sequence[float]], resamples: int = RESAMPLES, seed: int = 0, level: float = LEVEL
) -> tuple[float, float]:
    """95% interval of the episode mean, resampling objects: ``values`` maps object -> its episodes' values."""
    keys = [k for k in values if len(values[k])]
    if not keys:
        return (float("nan"), float("nan"))
    sums, counts = _sums(values, keys)
    w = _draws(len(keys), resamples, seed)
    means = (w @ sums) / np.maximum(w @ counts, 1e-12)
    lo, hi = np.quantile(means, [(1 - level) / 2, (1 + level) / 2])
    return (float(lo), float(hi))


def paired_difference_ci(
    a: Mapping[Hashable, Sequence[float]],
    b: Mapping[Hashable, Sequence[float]],
    resamples: int = RESAMPLES,
    seed: int = 0,
    level: float = LEVEL,
) -> dict[str, float | bool | list[float]]:
    """Mean of ``a`` minus mean of ``b`` over the objects both have, with a paired 95% bootstrap interval;
    ``separated`` says whether the interval excludes zero."""
    keys = [k for k in a if len(a[k]) and len(b.get(k, ()))]
    if not keys:
        nan = float("nan")
        return {"difference": nan, "ci95": [nan, nan], "separated": False, "objects": 0}
    sa, ca = _sums(a, keys)
    sb, cb = _sums(b, keys)
    w = _draws(len(keys), resamples, seed)
    diffs = (w @ sa) / (w @ ca) - (w @ sb) / (w @ cb)
    lo, hi = np.quantile(diffs, [(1 - level) / 2, (1 + level) / 2])
    diff = float(sa.sum() / ca.sum() - sb.sum() / cb.sum())
    return {
        "difference": diff,
        "ci95": [float(lo), float(hi)],
        "separated": bool(lo > 0 or hi < 0),
        "objects": len(keys),
    }


def paired_difference_ci_runs(
    a: Sequence[Mapping[Hashable, Sequence[float]]],
    b: Sequence[Mapping[Hashable, Sequence[float]]],
    resamples: int = RESAMPLES,
    seed: int = 0,
    level: float = LEVEL,
    paired_runs: bool = False,
) -> dict[str, float | bool | list[float]]:
    """:func:`paired_difference_ci` of two sides trained with several seeds, ``a`` and ``b`` one object -> values
    map per run: each resample draws the objects (the same for both sides) and, independently per side (unless
    ``paired_runs``), its runs with replacement, so the interval holds the seed-to-seed spread as well as the choice of objects. The
    difference itself is the pooled one (every run's episodes); with one run a side it is the objects' interval.
    Runs on different generated benchmarks (data seeds) hold different objects: a run counts for the objects it
    has. ``paired_runs`` (as many runs a side, aligned: ``a[i]`` and ``b[i]`` one trained model scored two ways,
    an evaluation-only option) draws the same runs for both sides, so the noise they share cancels."""
    if not a or not b:
        raise ValueError("paired_difference_ci_runs needs at least one run on each side")
    if paired_runs and len(a) != len(b):
        raise ValueError(f"paired runs need as many on each side, not {len(a)} and {len(b)}")

    def scored(maps: Sequence[Mapping[Hashable, Sequence[float]]]) -> dict[Hashable, None]:
        return {k: None for m in maps for k in m if len(m[k])}

    in_b = scored(b)
    keys = [k for k in scored(a) if k in in_b]  # objects both sides scored (a run may lack some: another data seed)
    if not keys:
        nan = float("nan")
        return {"difference": nan, "ci95": [nan, nan], "separated": False, "objects": 0, "runs": [len(a), len(b)]}
    w = _draws(len(keys), resamples, seed)  # [R, n] objects, shared by both sides
    rng = np.random.default_rng(seed + 1)

    def run_draws(k: int) -> np.ndarray:
        """``[R, k]``: how often each run is drawn in each resample."""
        picks = rng.integers(0, k, size=(resamples, k))
        return np.stack([np.bincount(row, minlength=k) for row in picks]).astype(float)

    def side(maps: Sequence[Mapping[Hashable, Sequence[float]]], times: np.ndarray) -> tuple[float, np.ndarray]:
        sums, counts = (np.stack(x) for x in zip(*(_sums(m, keys) for m in maps)))  # [k, n] each
        drawn = ((w @ sums.T) * times).sum(1) / np.maximum(((w @ counts.T) * times).sum(1), 1e-12)
        return float(sums.sum() / counts.sum()), drawn

    times_a = run_draws(len(a))
    mean_a, draws_a = side(a, times_a)
    mean_b, draws_b = side(b, times_a if paired_runs else run_draws(len(b)))
    lo, hi = np.quantile(draws_a - draws_b, [(1 - level) / 2, (1 + level) / 2])
    return {
        "difference": mean_a - mean_b,
        "ci95": [float(lo), float(hi)],
        "separated": bool(lo > 0 or hi < 0),
        "objects": len(keys),
        "runs": [len(a), len(b)],
    }
