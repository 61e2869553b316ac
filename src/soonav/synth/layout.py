"""Floor plans: typed rectangular rooms on 1-3 floors, doors between neighbours, a stairwell.

Every floor shares one footprint. A strip along x = 0 holds the stairwell (or an entryway
on one-floor houses) and a hallway; the rest of the floor is split recursively into rooms.
Doors form a spanning tree of the room adjacency (so every room is reachable) plus a few
extra doors between large rooms.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from soonav.synth.catalog import GROUND_ROOMS, SMALL_AREA, SMALL_ROOMS, UPPER_ROOMS

FLOOR_HEIGHT = 3.0
CEILING = 2.8
DOOR_WIDTH = 0.9
MIN_SIDE = 2.2
EPS = 1e-6


@dataclass
class Room:
    """An axis-aligned room on one floor."""

    index: int
    floor: int
    x0: float
    y0: float
    x1: float
    y1: float
    kind: str = ""

    @property
    def area(self) -> float:
        """Floor area in square metres."""
        return (self.x1 - self.x0) * (self.y1 - self.y0)

    @property
    def center(self) -> tuple[float, float]:
        """Centre of the floor rectangle."""
        return (self.x0 + self.x1) / 2, (self.y0 + self.y1) / 2

    @property
    def z0(self) -> float:
        """Floor height of the room's storey."""
        return self.floor * FLOOR_HEIGHT

    def contains(self, x: float, y: float, margin: float = 0.0) -> bool:
        """Whether (x, y) lies inside the room, ``margin`` metres from its walls."""
        return self.x0 + margin <= x <= self.x1 - margin and self.y0 + margin <= y <= self.y1 - margin


@dataclass(frozen=True)
class Door:
    """An opening in the wall shared by rooms ``a`` and ``b``.

    ``axis`` is the coordinate the wall is constant in ("x": the wall is the line x = ``at``),
    and the opening spans ``lo..hi`` along the other coordinate.
    """

    a: int
    b: int
    axis: str
    at: float
    lo: float
    hi: float

    @property
    def point(self) -> tuple[float, float]:
        """Centre of the opening."""
        mid = (self.lo + self.hi) / 2
        return (self.at, mid) if self.axis == "x" else (mid, self.at)

    def passes(self, p: np.ndarray, q: np.ndarray) -> bool:
        """Whether the segment p -> q (x, y) crosses the wall through this opening."""
        k, other = (0, 1) if self.axis == "x" else (1, 0)
        dp, dq = p[k] - self.at, q[k] - self.at
        if dp * dq > 0 or abs(dp - dq) < EPS:
            return False
        t = dp / (dp - dq)
        cross = p[other] + t * (q[other] - p[other])
        return self.lo <= cross <= self.hi


@dataclass
class Floorplan:
    """All rooms and doors of a house; ``stairs[f]`` is the stairwell room on floor f."""

    floors: int
    width: float
    depth: float
    rooms: list[Room]
    doors: list[Door]
    stairs: list[int] = field(default_factory=list)

    def doors_of(self, room: int) -> list[Door]:
        """Doors in the walls of a room."""
        return [d for d in self.doors if room in (d.a, d.b)]

    def neighbours(self, room: int) -> list[int]:
        """Rooms reachable through one door, plus the stairwells above and below."""
        out = [d.b if d.a == room else d.a for d in self.doors_of(room)]
        if room in self.stairs:
            f = self.stairs.index(room)
            out += [self.stairs[g] for g in (f - 1, f + 1) if 0 <= g < len(self.stairs)]
        return sorted(set(out))


def _split(rect: tuple[float, float, float, float], rng: np.random.Generator, max_area: float) -> list:
    x0, y0, x1, y1 = rect
    w, d = x1 - x0, y1 - y0
    can_x, can_y = w >= 2 * MIN_SIDE, d >= 2 * MIN_SIDE
    area = w * d
    if not (can_x or can_y) or (area <= max_area and rng.random() < 0.75) or area < 2 * SMALL_AREA * 0.8:
        return [rect]
    along_x = can_x and (not can_y or w > d or (abs(w - d) < 1.0 and rng.random() < 0.5))
    length = w if along_x else d
    cut = float(np.clip(rng.normal(0.5, 0.15) * length, MIN_SIDE, length - MIN_SIDE))
    cut = round(cut * 10) / 10
    if along_x:
        return _split((x0, y0, x0 + cut, y1), rng, max_area) + _split((x0 + cut, y0, x1, y1), rng, max_area)
    return _split((x0, y0, x1, y0 + cut), rng, max_area) + _split((x0, y0 + cut, x1, y1), rng, max_area)


def _shared_wall(a: Room, b: Room) -> tuple[str, float, float, float] | None:
    """(axis, at, lo, hi) of the wall two rooms share, when it is long enough for a door."""
    if a.floor != b.floor:
        return None
    for axis, (a0, a1, b0, b1), (alo, ahi, blo, bhi) in (
        ("x", (a.x0, a.x1, b.x0, b.x1), (a.y0, a.y1, b.y0, b.y1)),
        ("y", (a.y0, a.y1, b.y0, b.y1), (a.x0, a.x1, b.x0, b.x1)),
    ):
        at = a1 if abs(a1 - b0) < EPS else a0 if abs(a0 - b1) < EPS else None
        if at is None:
            continue
        lo, hi = max(alo, blo), min(ahi, bhi)
        if hi - lo >= DOOR_WIDTH + 0.4:
            return axis, at, lo, hi
    return None


def _pick(options: tuple[tuple[str, float], ...], rng: np.random.Generator, used: dict[str, int]) -> str:
    names = [n for n, _ in options]
    weights = np.array([w / (1 + 4 * used.get(n, 0)) for n, w in options])
    return names[int(rng.choice(len(names), p=weights / weights.sum()))]


def _assign_kinds(rooms: list[Room], floor: int, floors: int, rng: np.random.Generator) -> None:
    used: dict[str, int] = {}
    big = sorted((r for r in rooms if not r.kind and r.area >= SMALL_AREA), key=lambda r: -r.area)
    small = [r for r in rooms if not r.kind and r.area < SMALL_AREA]
    options = GROUND_ROOMS if floor == 0 else UPPER_ROOMS
    must = ["living room", "kitchen"] if floor == 0 else ["bedroom"]
    if floors == 1:
        must = ["living room", "kitchen", "bedroom"]
    for k, room in enumerate(big):
        kind = must[k] if k < len(must) else _pick(options, rng, used)
        if floor == 0 and kind == "garage" and room.area < 15:
            kind = "office"
        room.kind = kind
        used[kind] = used.get(kind, 0) + 1
    for room in small:
        room.kind = _pick(SMALL_ROOMS, rng, used)
        used[room.kind] = used.get(room.kind, 0) + 1
    if floor > 0 and "bathroom" not in used and len(big) > 1:
        big[-1].kind = "bathroom"


def _doors(rooms: list[Room], rng: np.random.Generator) -> list[Door]:
    walls = {}
    for i in range(len(rooms)):
        for j in range(i + 1, len(rooms)):
            wall = _shared_wall(rooms[i], rooms[j])
            if wall is not None:
                walls[(i, j)] = wall
    small = {"closet", "toilet", "laundry room", "bathroom"}

    def cost(i: int, j: int) -> float:
        kinds = {rooms[i].kind, rooms[j].kind}
        c = rng.random()
        if kinds & {"hallway", "stairs", "entryway"}:
            c -= 1.0
        if kinds & small and len(kinds & small) == 2:
            c += 2.0
        return c

    # Prim's spanning tree from room 0 (the stairwell / entryway) over random costs.
    edges = sorted(walls, key=lambda e: (cost(*e), e))
    in_tree, chosen = {0}, []
    while len(in_tree) < len(rooms):
        for e in edges:
            if (e[0] in in_tree) != (e[1] in in_tree):
                chosen.append(e)
                in_tree.update(e)
                break
        else:
            break  # disconnected layout: cannot happen with a rectangular partition
    for e in edges:
        if e not in chosen and not ({rooms[e[0]].kind, rooms[e[1]].kind} & small) and rng.random() < 0.3:
            chosen.append(e)
    doors = []
    for i, j in sorted(chosen):
        axis, at, lo, hi = walls[(i, j)]
        low, high = lo + 0.2 + DOOR_WIDTH / 2, hi - 0.2 - DOOR_WIDTH / 2
        # a wall of just DOOR_WIDTH + 0.4 can round to low > high by an ulp: the door goes in its middle
        mid = float(rng.uniform(low, high)) if high >= low else (lo + hi) / 2
        doors.append(Door(rooms[i].index, rooms[j].index, axis, at, mid - DOOR_WIDTH / 2, mid + DOOR_WIDTH / 2))
    return doors


def make_floorplan(
    rng: np.random.Generator, floors: int, width: float, depth: float, max_room_area: float
) -> Floorplan:
    """A house of ``floors`` storeys on a ``width`` x ``depth`` metre footprint."""
    strip = round(float(rng.uniform(2.4, 3.0)), 1)
    stair_depth = round(float(rng.uniform(3.4, 4.4)), 1)
    rooms: list[Room] = []
    doors: list[Door] = []
    stairs: list[int] = []
    for floor in range(floors):
        base = len(rooms)
        first = Room(base, floor, 0.0, 0.0, strip, stair_depth, "stairs" if floors > 1 else "entryway")
        hall = Room(base + 1, floor, 0.0, stair_depth, strip, depth, "hallway")
        parts = _split((strip, 0.0, width, depth), rng, max_room_area)
        floor_rooms = [first, hall] + [Room(base + 2 + k, floor, *p) for k, p in enumerate(parts)]
        _assign_kinds(floor_rooms, floor, floors, rng)
        local = [Room(k, r.floor, r.x0, r.y0, r.x1, r.y1, r.kind) for k, r in enumerate(floor_rooms)]
        for d in _doors(local, rng):
            doors.append(Door(d.a + base, d.b + base, d.axis, d.at, d.lo, d.hi))
        rooms += floor_rooms
        stairs.append(base)
    return Floorplan(floors, width, depth, rooms, doors, stairs if floors > 1 else [])
