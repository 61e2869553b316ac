"""Uncertainty of a table cell: a bootstrap over objects (an object's episodes resampled together).

Episodes of one object share its difficulty, so they are not independent draws: the unit
resampled is the object (every start, instruction group and seed of it at once). Differences
between two agents are paired: both are resampled with the same objects.

A difference between two configs trained with several seeds also carries the training's own noise: two runs
that differ in next to nothing (one training label in hundreds) end several SR points apart, and resampling objects alone
cannot see that. :func:`paired_difference_ci_runs` resamples the seeds (runs) of each side as well as the objects.

Objects of one house share its layout, so a split of few houses (fao-reverie's unseen ones hold 5) varies from
house to house more than its objects alone show. Every function here takes ``group_of`` (object -> its house, e.g.
:func:`house_of` for the reports' ``(..., scan, object id)`` keys) for a two-stage bootstrap: the houses are drawn with
replacement, then each drawn house's objects with replacement (a house drawn twice is two draws of its objects).
With one house it is the objects' bootstrap.
"""

from __future__ import annotations

from collections.abc import Callable, Hashable, Mapping, Sequence

import numpy as np

#: Resamples of a bootstrap; 95% percentile intervals.
RESAMPLES = 2000
LEVEL = 0.95


def _sums(values: Mapping[Hashable, Sequence[float]], keys: Sequence[Hashable]) -> tuple[np.ndarray, np.ndarray]:
    sums = np.array([float(np.sum(values.get(k, ()))) for k in keys])
    counts = np.array([len(values.get(k, ())) for k in keys], dtype=float)
    return sums, counts


#: An object's group (its house) for the two-stage bootstrap; None resamples the objects alone.
GroupOf = Callable[[Hashable], Hashable] | None


def house_of(key: Hashable) -> Hashable:
    """The house of a reports' object key, the key without its last part (the object id): ``(scan,)`` of
    ``(scan, object id)``, ``(data seed, scan)`` of a report's ``(data seed, scan, object id)``."""
    if not isinstance(key, tuple) or len(key) < 2:
        raise ValueError(f"a house needs an object key (..., scan, object id), not {key!r}")
    return key[:-1]


def _counts(picks: np.ndarray, n: int) -> np.ndarray:
    """``[R, n]``: how often each of ``n`` indices appears in each row of ``picks`` (``[R, k]``, -1 for none)."""
    rows = np.broadcast_to(np.arange(len(picks))[:, None], picks.shape)
    kept = picks >= 0
    flat = rows[kept] * n + picks[kept]
    return np.bincount(flat, minlength=len(picks) * n).reshape(len(picks), n).astype(float)


def _draws(keys: Sequence[Hashable], resamples: int, seed: int, group_of: GroupOf = None) -> np.ndarray:
    """``[resamples, len(keys)]`` counts: how often each object is drawn in each resample; with ``group_of``, the
    two-stage draw (houses, then each drawn house's objects)."""
    n = len(keys)
    rng = np.random.default_rng(seed)
    if group_of is None:
        return _counts(rng.integers(0, n, size=(resamples, n)), n)
    groups: dict[Hashable, list[int]] = {}
    for i, k in enumerate(keys):
        groups.setdefault(group_of(k), []).append(i)
    members = list(groups.values())
    times = _counts(rng.integers(0, len(members), size=(resamples, len(members))), len(members)).astype(int)
    out = np.zeros((resamples, n))
    for g, idx in enumerate(members):
        totals = times[:, g] * len(idx)  # a house drawn t times: t draws of its objects
        if not totals.any():
            continue
        picks = rng.integers(0, len(idx), size=(resamples, int(totals.max())))
        picks[np.arange(picks.shape[1])[None, :] >= totals[:, None]] = -1
        out[:, idx] = _counts(picks, len(idx))
    return out


def bootstrap_ci(
    values: Mapping[Hashable, Sequence[float]],
    resamples: int = RESAMPLES,
    seed: int = 0,
    level: float = LEVEL,
    group_of: GroupOf = None,
) -> tuple[float, float]:
    """95% interval of the episode mean, resampling objects (and, with ``group_of``, their houses first):
    ``values`` maps object -> its episodes' values."""
    keys = [k for k in values if len(values[k])]
    if not keys:
        return (float("nan"), float("nan"))
    sums, counts = _sums(values, keys)
    w = _draws(keys, resamples, seed, group_of)
    means = (w @ sums) / np.maximum(w @ counts, 1e-12)
    lo, hi = np.quantile(means, [(1 - level) / 2, (1 + level) / 2])
    return (float(lo), float(hi))


def paired_difference_ci(
    a: Mapping[Hashable, Sequence[float]],
    b: Mapping[Hashable, Sequence[float]],
    resamples: int = RESAMPLES,
    seed: int = 0,
    level: float = LEVEL,
    group_of: GroupOf = None,
) -> dict[str, float | bool | list[float]]:
    """Mean of ``a`` minus mean of ``b`` over the objects both have, with a paired 95% bootstrap interval
    (houses first with ``group_of``); ``separated`` says whether the interval excludes zero."""
    keys = [k for k in a if len(a[k]) and len(b.get(k, ()))]
    if not keys:
        nan = float("nan")
        return {"difference": nan, "ci95": [nan, nan], "separated": False, "objects": 0}
    sa, ca = _sums(a, keys)
    sb, cb = _sums(b, keys)
    w = _draws(keys, resamples, seed, group_of)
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
    group_of: GroupOf = None,
) -> dict[str, float | bool | list[float]]:
    """:func:`paired_difference_ci` of two sides trained with several seeds, ``a`` and ``b`` one object -> values
    map per run: each resample draws the objects (the same for both sides) and, independently per side (unless
    ``paired_runs``), its runs with replacement, so the interval holds the seed-to-seed spread as well as the choice of objects. The
    difference itself is the pooled one (every run's episodes); with one run a side it is the objects' interval.
    Runs on different generated benchmarks (data seeds) hold different objects: a run counts for the objects it
    has. ``paired_runs`` (as many runs a side, aligned: ``a[i]`` and ``b[i]`` one trained model scored two ways,
    an evaluation-only option) draws the same runs for both sides, so the noise they share cancels. ``group_of``
    draws the objects house by house."""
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
    w = _draws(keys, resamples, seed, group_of)  # [R, n] objects, shared by both sides
    rng = np.random.default_rng(seed + 1)

    def run_draws(k: int) -> np.ndarray:
        """``[R, k]``: how often each run is drawn in each resample."""
        return _counts(rng.integers(0, k, size=(resamples, k)), k)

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


def paired_difference_ci_houses(
    a: Mapping[Hashable, Sequence[float]], b: Mapping[Hashable, Sequence[float]], group_of: GroupOf = house_of
) -> dict[str, float | bool | list[float]]:
    """:func:`paired_difference_ci` over objects with the houses-first interval beside it (``ci95_houses``,
    ``separated_houses``; ``group_of`` the house of an object key)."""
    diff = paired_difference_ci(a, b)
    houses = paired_difference_ci(a, b, group_of=group_of)
    diff.update(ci95_houses=houses["ci95"], separated_houses=houses["separated"])
    return diff
