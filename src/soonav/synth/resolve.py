"""Structured scene descriptions and the resolver that finds the objects a description fits.

A :class:`Description` holds what its text says: the target's category and attributes,
its relations to other objects, its room type, storey and the room's notable objects, and
the types of the neighbouring rooms. :func:`resolve` returns every object of the house
that satisfies all of it; a usable description resolves to exactly its own object.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

from soonav.synth.house import SynthHouse
from soonav.synth.relations import relations


@dataclass(frozen=True)
class Mention:
    """An object as the text names it: category, some attributes, optionally how many."""

    category: str
    attributes: tuple[tuple[str, str], ...] = ()
    count: int | None = None

    def matches(self, obj) -> bool:
        """Whether an object has this category and every named attribute."""
        return obj.name == self.category and all(obj.attributes.get(k) == v for k, v in self.attributes)


@dataclass(frozen=True)
class Relation:
    """``kind`` (see :data:`soonav.synth.relations.KINDS`) of the target to an ``other`` object."""

    kind: str
    other: Mention


@dataclass(frozen=True)
class Description:
    """The structured content of one five-part description."""

    obj_id: str
    target: Mention
    relations: tuple[Relation, ...]
    region: str
    floor: int | None
    traits: tuple[Mention, ...]
    nearby: tuple[str, ...]


class SceneFacts:
    """Per-house lookups the resolver needs: room members, room neighbours, pairwise relations."""

    def __init__(self, house: SynthHouse):
        self.house = house
        self._rel: dict[tuple[int, int], frozenset[str]] = {}

    @cached_property
    def members(self) -> dict[int, list[int]]:
        """Object indices of each room."""
        out: dict[int, list[int]] = {r.index: [] for r in self.house.plan.rooms}
        for k, obj in enumerate(self.house.objects):
            out[obj.room].append(k)
        return out

    @cached_property
    def neighbour_kinds(self) -> dict[int, frozenset[str]]:
        """Types of the rooms one door (or one flight of stairs) away from each room."""
        plan = self.house.plan
        return {r.index: frozenset(plan.rooms[n].kind for n in plan.neighbours(r.index)) for r in plan.rooms}

    def relation(self, a: int, b: int) -> frozenset[str]:
        """Cached :func:`relations` of object ``a`` to object ``b``."""
        key = (a, b)
        got = self._rel.get(key)
        if got is None:
            got = self._rel[key] = relations(self.house.objects[a], self.house.objects[b])
        return got

    def satisfies(self, k: int, desc: Description) -> bool:
        """Whether object ``k`` fits every part of ``desc``."""
        house, obj = self.house, self.house.objects[k]
        room = house.plan.rooms[obj.room]
        if not desc.target.matches(obj) or room.kind != desc.region:
            return False
        if desc.floor is not None and room.floor != desc.floor:
            return False
        if not set(desc.nearby) <= self.neighbour_kinds[room.index]:
            return False
        others = [j for j in self.members[room.index] if j != k]
        for trait in desc.traits:
            hits = [j for j in others if trait.matches(house.objects[j])]
            if (trait.count is None and not hits) or (trait.count is not None and len(hits) != trait.count):
                return False
        for rel in desc.relations:
            if not any(rel.other.matches(house.objects[j]) and rel.kind in self.relation(k, j) for j in others):
                return False
        return True


def resolve(house: SynthHouse, desc: Description, facts: SceneFacts | None = None) -> list[str]:
    """Ids of every object in the house that the description fits."""
    facts = facts or SceneFacts(house)
    return [house.objects[k].obj_id for k in range(len(house.objects)) if facts.satisfies(k, desc)]
