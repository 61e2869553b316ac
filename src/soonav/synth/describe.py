"""Choosing what a description says about a target so that it singles the target out.

Start from a typical description (2-3 attributes, two relations, the room type and
storey, one or two neighbouring room types), resolve it against the house, and enrich it
step by step (a trait of the room, more attributes, a third relation, more neighbours)
until only the target fits; give up on targets that stay ambiguous.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from soonav.synth.catalog import NOT_TARGETS
from soonav.synth.resolve import Description, Mention, Relation, SceneFacts

ATTRIBUTE_ORDER = ("size", "shape", "color", "material")
REL_PRIORITY = {
    "on": 0,
    "under": 0,
    "above": 1,
    "below": 1,
    "in front of": 2,
    "next to": 2,
    "left of": 3,
    "right of": 3,
}


def _attrs(obj, keys) -> tuple[tuple[str, str], ...]:
    return tuple((k, obj.attributes[k]) for k in ATTRIBUTE_ORDER if k in keys)


def _relation_options(facts: SceneFacts, k: int, rng: np.random.Generator) -> list[Relation]:
    """One relation per other object of the room (its most telling kind), best first."""
    house, obj = facts.house, facts.house.objects[k]
    scored = []
    for j in facts.members[obj.room]:
        other = house.objects[j]
        if j == k or other.name == obj.name:
            continue
        kinds = sorted(facts.relation(k, j), key=lambda s: (REL_PRIORITY[s], s))
        if not kinds:
            continue
        dist = float(np.linalg.norm(other.center - obj.center))
        color = (("color", other.attributes["color"]),) if rng.random() < 0.3 else ()
        scored.append(
            (REL_PRIORITY[kinds[0]] + dist * 0.3 + rng.random(), Relation(kinds[0], Mention(other.name, color)))
        )
    scored.sort(key=lambda t: t[0])
    out, names = [], set()
    for _, rel in scored:  # distinct other categories first
        if rel.other.category not in names:
            out.append(rel)
            names.add(rel.other.category)
    return out + [r for _, r in scored if r not in out]


def _trait_options(facts: SceneFacts, k: int, rng: np.random.Generator) -> list[Mention]:
    house, obj = facts.house, facts.house.objects[k]
    counts: dict[str, list[int]] = {}
    for j in facts.members[obj.room]:
        if j != k and house.objects[j].name != obj.name:
            counts.setdefault(house.objects[j].name, []).append(j)
    options = []
    for name in sorted(counts, key=lambda n: (rng.random(), n)):
        members = counts[name]
        if len(members) in (2, 3) and rng.random() < 0.5:
            options.append(Mention(name, (), len(members)))
        else:
            other = house.objects[members[0]]
            options.append(Mention(name, (("color", other.attributes["color"]),)))
    return options


def describe_target(facts: SceneFacts, k: int, rng: np.random.Generator) -> Description | None:
    """A description that resolves to object ``k`` only, or None when none was found."""
    house, obj = facts.house, facts.house.objects[k]
    if obj.name in NOT_TARGETS or not house.objects_index.viewpoints_of(obj.obj_id):
        return None
    rels = _relation_options(facts, k, rng)
    if len(rels) < 2:
        return None
    room = house.plan.rooms[obj.room]
    keys = list(rng.permutation(ATTRIBUTE_ORDER))
    n_attr = 2 if rng.random() < 0.3 else 3
    nearby = sorted(facts.neighbour_kinds[room.index] - {room.kind})
    nearby = [str(n) for n in rng.permutation(nearby)] if nearby else []
    if not nearby and room.kind in facts.neighbour_kinds[room.index]:
        nearby = [room.kind]  # only rooms of its own type next to it: "next to another bedroom"
    traits = _trait_options(facts, k, rng)
    desc = Description(
        obj_id=obj.obj_id,
        target=Mention(obj.name, _attrs(obj, keys[:n_attr])),
        relations=tuple(rels[:2]),
        region=room.kind,
        floor=room.floor if house.plan.floors > 1 else None,
        traits=tuple(traits[:1]) if rng.random() < 0.35 else (),
        nearby=tuple(nearby[:2]) if len(nearby) >= 2 and rng.random() < 0.85 else tuple(nearby[:1]),
    )
    steps = [
        lambda d: replace(d, traits=tuple(traits[: max(1, len(d.traits))])),
        lambda d: replace(d, target=Mention(obj.name, _attrs(obj, ATTRIBUTE_ORDER))),
        lambda d: replace(d, relations=tuple(rels[:3])),
        lambda d: replace(d, nearby=tuple(nearby[:3])),
        lambda d: replace(d, traits=tuple(traits[:2])),
    ]
    for step in [None, *steps]:
        if step is not None:
            desc = step(desc)
        if [j for j in range(len(house.objects)) if facts.satisfies(j, desc)] == [k]:
            return desc
    return None
