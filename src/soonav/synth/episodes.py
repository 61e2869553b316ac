"""FAO items of a generated house: targets, start points by the FAO protocol, reference paths."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from soonav.datasets.episode import FaoItem
from soonav.datasets.sampling import reference_path, sample_start
from soonav.synth.describe import describe_target
from soonav.synth.house import SynthHouse
from soonav.synth.resolve import Description, SceneFacts
from soonav.synth.text import render


@dataclass
class PlannedItem:
    """An item before ids are assigned: its FaoItem (instr_id 0), description and start thresholds."""

    item: FaoItem
    description: Description
    thresholds: tuple[float, ...]


def choose_descriptions(house: SynthHouse, count: int, rng: np.random.Generator) -> list[Description]:
    """Up to ``count`` uniquely resolving descriptions of distinct objects, in random object order."""
    facts = SceneFacts(house)
    out = []
    for k in rng.permutation(len(house.objects)):
        desc = describe_target(facts, int(k), rng)
        if desc is not None:
            out.append(desc)
            if len(out) == count:
                break
    return out


def sample_starts(
    house: SynthHouse, target_idx: list[int], n: int, rng: np.random.Generator, min_distance: float, avoid=frozenset()
) -> list[tuple[int, float]]:
    """``n`` start points (distinct, and not in ``avoid`` when possible) with the threshold each met."""
    out: list[tuple[int, float]] = []
    taken = set(avoid)
    for _ in range(n):
        got = None
        for _attempt in range(30):
            got = sample_start(house.graph, target_idx, rng, min_distance)
            if got[0] not in taken:
                break
        assert got is not None
        taken.add(got[0])
        out.append(got)
    return out


def make_item(
    house: SynthHouse,
    desc: Description,
    rng: np.random.Generator,
    starts: int,
    groups: int,
    min_distance: float,
    instructions: tuple[tuple[str, ...], ...] | None = None,
    avoid=frozenset(),
) -> PlannedItem:
    """One item: targets at every viewpoint that sees the object, ``starts`` sampled starts."""
    targets = house.objects_index.targets(desc.obj_id)
    target_idx = [house.graph.idx(t.viewpoint) for t in targets]
    picked = sample_starts(house, target_idx, starts, rng, min_distance, avoid)
    paths = tuple(tuple(reference_path(house.graph, s, target_idx)) for s, _ in picked)
    if instructions is None:
        instructions = tuple(render(desc, rng) for _ in range(groups))
    item = FaoItem(instr_id=0, scan=house.scan, paths=paths, instructions=instructions, targets=targets)
    return PlannedItem(item, desc, tuple(t for _, t in picked))
