"""Furnishing rooms: objects with attributes and axis-aligned 3-D boxes, placed by rules.

Floor-standing furniture goes against walls (clear of doors), in corners or in the middle;
pictures and windows hang on walls; pillows, lamps and vases rest on their supports;
chairs surround tables. Each object faces into the room (``facing``), which is what
"in front of" and "left of" are measured against.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from soonav.synth.catalog import CATEGORIES, COLORS, MATERIALS, ROOM_CONTENTS, Category
from soonav.synth.layout import CEILING, Floorplan, Room


@dataclass
class Object3D:
    """A generated object: category, room, box (centre and half extents) and looks."""

    obj_id: str
    name: str
    room: int
    center: np.ndarray
    half: np.ndarray
    facing: tuple[float, float] | None
    attributes: dict[str, str] = field(default_factory=dict)
    support: int | None = None  # index (in the house's object list) of what it rests on

    @property
    def lo(self) -> np.ndarray:
        """Lower box corner."""
        return self.center - self.half

    @property
    def hi(self) -> np.ndarray:
        """Upper box corner."""
        return self.center + self.half

    @property
    def word(self) -> str:
        """The category as words."""
        return self.name.replace("#", " ")

    def corners(self) -> np.ndarray:
        """The 8 box corners ``[8, 3]``."""
        signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=np.float64)
        return self.center + signs * self.half


def _attributes(cat: Category, scale: float, rng: np.random.Generator) -> dict[str, str]:
    if scale < 0.88:
        size = "short" if "tall" in cat.shapes and rng.random() < 0.5 else "small"
    elif scale > 1.12:
        size = "tall" if "tall" in cat.shapes and rng.random() < 0.5 else "large"
    else:
        size = "medium-sized"
    color, material = str(rng.choice(COLORS[cat.palette])), str(rng.choice(MATERIALS[cat.palette]))
    # no "tall, tall" or "short, tall": a tall/short size takes a shape other than "tall" when there is one
    shapes = [s for s in cat.shapes if s != "tall"] if size in ("tall", "short") else list(cat.shapes)
    shape = str(rng.choice(shapes or cat.shapes))
    if shape == "tall" and size in ("tall", "short"):
        size = "large" if size == "tall" else "small"
    return {"color": color, "material": material, "size": size, "shape": shape}


_SIDES = ((0.0, 1.0), (0.0, -1.0), (1.0, 0.0), (-1.0, 0.0))  # inward normals of the S, N, W, E walls


class _RoomFurnisher:
    """Places the objects of one room, avoiding overlaps and door openings."""

    def __init__(self, plan: Floorplan, room: Room, rng: np.random.Generator, objects: list[Object3D]):
        self.room, self.rng, self.objects = room, rng, objects
        self.first = len(objects)
        self.blocked: list[tuple[float, float, float, float]] = []  # floor footprints and door zones
        self.hung: list[tuple[float, float, float, float, float, float]] = []
        for door in plan.doors_of(room.index):
            px, py = door.point
            self.blocked.append((px - 0.9, py - 0.9, px + 0.9, py + 0.9))
        self.n_doors = len(self.blocked)

    # --- helpers ----------------------------------------------------------------------------
    def _mine(self, names: str) -> list[int]:
        wanted = set(names.split(","))
        return [k for k in range(self.first, len(self.objects)) if self.objects[k].name in wanted]

    def _free(self, lo: np.ndarray, hi: np.ndarray, boxes: list) -> bool:
        r = self.room
        if lo[0] < r.x0 + 0.02 or lo[1] < r.y0 + 0.02 or hi[0] > r.x1 - 0.02 or hi[1] > r.y1 - 0.02:
            return False
        dim = len(lo)
        return all(any(hi[k] <= b[k] or lo[k] >= b[k + dim] for k in range(dim)) for b in boxes)

    def _wall_box(self, side: tuple[float, float], w: float, d: float, along: float, gap: float = 0.02):
        """Centre (x, y) and half extents (x, y) of a w x d footprint against a wall."""
        r = self.room
        nx, ny = side
        if nx == 0.0:  # south/north wall: width runs along x
            y = r.y0 + gap + d / 2 if ny > 0 else r.y1 - gap - d / 2
            return np.array([along, y]), np.array([w / 2, d / 2])
        x = r.x0 + gap + d / 2 if nx > 0 else r.x1 - gap - d / 2
        return np.array([x, along]), np.array([d / 2, w / 2])

    def _wall_range(self, side: tuple[float, float], w: float) -> tuple[float, float]:
        r = self.room
        lo, hi = (r.x0, r.x1) if side[0] == 0.0 else (r.y0, r.y1)
        return lo + w / 2 + 0.05, hi - w / 2 - 0.05

    def _add(self, cat: Category, scale: float, center: np.ndarray, half: np.ndarray, facing, support=None) -> int:
        obj = Object3D(
            obj_id=str(len(self.objects)),
            name=cat.name,
            room=self.room.index,
            center=np.round(center, 3),
            half=np.round(half, 3),
            facing=facing,
            attributes=_attributes(cat, scale, self.rng),
            support=support,
        )
        self.objects.append(obj)
        return len(self.objects) - 1

    def _floor_item(self, cat, scale, center_xy, half_xy, facing) -> int | None:
        lo, hi = center_xy - half_xy, center_xy + half_xy
        if not self._free(lo, hi, self.blocked):
            return None
        self.blocked.append((lo[0], lo[1], hi[0], hi[1]))
        h = cat.size[2] * scale
        return self._add(cat, scale, np.array([*center_xy, self.room.z0 + h / 2]), np.array([*half_xy, h / 2]), facing)

    # --- placements -------------------------------------------------------------------------
    def wall(self, cat: Category, scale: float, corner: bool = False) -> int | None:
        w, d = cat.size[0] * scale, cat.size[1] * scale
        for _ in range(25):
            side = _SIDES[int(self.rng.integers(4))]
            lo, hi = self._wall_range(side, w)
            if hi < lo:
                continue
            along = (lo if self.rng.random() < 0.5 else hi) if corner else float(self.rng.uniform(lo, hi))
            c, half = self._wall_box(side, w, d, along)
            k = self._floor_item(cat, scale, c, half, side)
            if k is not None:
                return k
        return None

    def center(self, cat: Category, scale: float) -> int | None:
        w, d = cat.size[0] * scale, cat.size[1] * scale
        cx, cy = self.room.center
        for _ in range(15):
            c = np.array([cx, cy]) + self.rng.normal(0.0, 0.4, 2)
            rot = self.rng.random() < 0.5
            half = np.array([d / 2, w / 2] if rot else [w / 2, d / 2])
            facing = _SIDES[int(self.rng.integers(4))]
            if cat.size[2] < 0.05:  # rugs and mats lie under everything: only doors block them
                lo, hi = c - half, c + half
                if self._free(lo, hi, []):
                    return self._add(cat, scale, np.array([*c, self.room.z0 + 0.01]), np.array([*half, 0.01]), facing)
                continue
            k = self._floor_item(cat, scale, c, half, facing)
            if k is not None:
                return k
        return None

    def hang(self, cat: Category, scale: float, over: int | None = None) -> int | None:
        w, h = cat.size[0] * scale, cat.size[2] * scale
        for attempt in range(25):
            if over is not None and attempt < 5:
                base = self.objects[over]
                side = base.facing
                along = float(base.center[0] if side[0] == 0.0 else base.center[1])
                z = max(base.hi[2] + 0.25 + h / 2, self.room.z0 + cat.height)
            else:
                side = _SIDES[int(self.rng.integers(4))]
                lo, hi = self._wall_range(side, w)
                if hi < lo:
                    continue
                along, z = float(self.rng.uniform(lo, hi)), self.room.z0 + cat.height
            z = min(z, self.room.z0 + CEILING - h / 2 - 0.02)
            c, half = self._wall_box(side, w, cat.size[1], along, gap=0.0)
            box = (c[0] - half[0], c[1] - half[1], z - h / 2, c[0] + half[0], c[1] + half[1], z + h / 2)
            doors = [(b[0], b[1], self.room.z0, b[2], b[3], self.room.z0 + 2.2) for b in self.blocked[: self.n_doors]]
            if self._free(np.array(box[:3]), np.array(box[3:]), self.hung + doors):
                self.hung.append(box)
                return self._add(cat, scale, np.array([*c, z]), np.array([*half, h / 2]), side)
        return None

    def on(self, cat: Category, scale: float, supports: list[int]) -> int | None:
        if not supports:
            return None
        base = self.objects[supports[int(self.rng.integers(len(supports)))]]
        w = min(cat.size[0] * scale, 2 * base.half[0] * 0.8)
        d = min(cat.size[1] * scale, 2 * base.half[1] * 0.8)
        room_x = base.half[0] - w / 2
        room_y = base.half[1] - d / 2
        c = base.center[:2] + self.rng.uniform(-1, 1, 2) * np.array([room_x, room_y]) * 0.8
        h = cat.size[2] * scale
        support = self.objects.index(base)
        return self._add(
            cat, scale, np.array([*c, base.hi[2] + h / 2]), np.array([w / 2, d / 2, h / 2]), base.facing, support
        )

    def beside(self, cat: Category, scale: float, anchors: list[int]) -> int | None:
        w, d = cat.size[0] * scale, cat.size[1] * scale
        for k in self.rng.permutation(anchors) if anchors else []:
            base = self.objects[int(k)]
            if base.facing is None:
                continue
            fx, fy = base.facing
            along_axis = 0 if fx == 0.0 else 1
            for sign in self.rng.permutation([-1.0, 1.0]):
                c = base.center[:2].copy()
                c[along_axis] += sign * (base.half[along_axis] + 0.08 + w / 2)
                # keep the back against the same wall
                back = base.center[1 - along_axis] - (fy if along_axis == 0 else fx) * base.half[1 - along_axis]
                c[1 - along_axis] = back + (fy if along_axis == 0 else fx) * d / 2
                half = np.array([w / 2, d / 2]) if along_axis == 0 else np.array([d / 2, w / 2])
                got = self._floor_item(cat, scale, c, half, base.facing)
                if got is not None:
                    return got
        return self.wall(cat, scale)

    def front(self, cat: Category, scale: float, anchors: list[int], gap: float) -> int | None:
        w, d = cat.size[0] * scale, cat.size[1] * scale
        for k in self.rng.permutation(anchors) if anchors else []:
            base = self.objects[int(k)]
            if base.facing is None:
                continue
            f = np.array(base.facing)
            depth = base.half[0] if f[0] != 0.0 else base.half[1]
            c = base.center[:2] + f * (depth + gap + d / 2)
            c += np.array([-f[1], f[0]]) * self.rng.uniform(-0.2, 0.2)
            half = np.array([w / 2, d / 2]) if f[0] == 0.0 else np.array([d / 2, w / 2])
            got = self._floor_item(
                cat, scale, c, half, (-f[0], -f[1]) if cat.name in ("chair", "stool") else base.facing
            )
            if got is not None:
                return got
        return None

    def around(self, cat: Category, scale: float, anchors: list[int], count: int) -> list[int]:
        if not anchors:
            return []
        base = self.objects[anchors[0]]
        long_x = base.half[0] >= base.half[1]
        d = cat.size[1] * scale
        slots = []
        for sign in (1.0, -1.0):
            for off in (-0.45, 0.45):
                if long_x:
                    slots.append(
                        ((base.center[0] + off, base.center[1] + sign * (base.half[1] + 0.1 + d / 2)), (0.0, -sign))
                    )
                else:
                    slots.append(
                        ((base.center[0] + sign * (base.half[0] + 0.1 + d / 2), base.center[1] + off), (-sign, 0.0))
                    )
        for sign in (1.0, -1.0):
            if long_x:
                slots.append(((base.center[0] + sign * (base.half[0] + 0.1 + d / 2), base.center[1]), (-sign, 0.0)))
            else:
                slots.append(((base.center[0], base.center[1] + sign * (base.half[1] + 0.1 + d / 2)), (0.0, -sign)))
        out = []
        w = cat.size[0] * scale
        for slot, facing in slots[:count]:
            half = np.array([w / 2, d / 2]) if facing[0] == 0.0 else np.array([d / 2, w / 2])
            got = self._floor_item(cat, scale, np.array(slot), half, facing)
            if got is not None:
                out.append(got)
        return out

    def ceiling(self, cat: Category, scale: float) -> int | None:
        tables = self._mine("table")
        c = self.objects[tables[0]].center[:2] if tables else np.array(self.room.center)
        c = c + self.rng.normal(0.0, 0.3, 2) if not tables else c
        w, h = cat.size[0] * scale, cat.size[2] * scale
        z = self.room.z0 + CEILING - h / 2
        return self._add(cat, scale, np.array([*c, z]), np.array([w / 2, w / 2, h / 2]), None)

    # --- one category -----------------------------------------------------------------------
    def place(self, cat: Category, count: int) -> None:
        kind, _, arg = cat.place.partition(":")
        if kind == "around":
            scale = float(self.rng.uniform(0.9, 1.1))
            self.around(cat, scale, self._mine(arg), count)
            return
        for _ in range(count):
            scale = float(self.rng.uniform(0.75, 1.3))
            if kind == "wall":
                got = self.wall(cat, scale)
            elif kind == "corner":
                got = self.wall(cat, scale, corner=True)
            elif kind == "center":
                got = self.center(cat, scale)
            elif kind == "hang":
                got = self.hang(cat, scale)
            elif kind == "above":
                anchors = [
                    k for k in self._mine(arg) if self.objects[k].facing is not None and self.objects[k].support is None
                ]
                anchors += [k for k in self._mine(arg) if self.objects[k].support is not None]
                got = self.hang(cat, scale, over=anchors[int(self.rng.integers(len(anchors)))] if anchors else None)
            elif kind == "ceiling":
                got = self.ceiling(cat, scale)
            elif kind == "on":
                got = self.on(cat, scale, self._mine(arg))
            elif kind == "beside":
                got = self.beside(cat, scale, self._mine(arg))
            elif kind == "front":
                got = self.front(cat, scale, self._mine(arg), 0.05 if cat.name in ("chair", "stool") else 0.45)
                if got is None and cat.name in ("chair", "stool"):
                    got = self.center(cat, scale)
            else:  # pragma: no cover - catalogue error
                raise ValueError(f"unknown placement {cat.place!r}")
            if got is None:
                return


def furnish(plan: Floorplan, rng: np.random.Generator) -> list[Object3D]:
    """Objects for every room of a floor plan (ids are their list positions)."""
    objects: list[Object3D] = []
    for room in plan.rooms:
        furnisher = _RoomFurnisher(plan, room, rng, objects)
        for name, lo, hi, prob in ROOM_CONTENTS[room.kind]:
            if rng.random() < prob:
                furnisher.place(CATEGORIES[name], int(rng.integers(lo, hi + 1)))
    return objects
