"""Spatial relations between two objects of a room, computed from their 3-D boxes.

``relations(a, b)`` says how ``a`` relates to ``b``: "on" (a rests on b), "under" (b rests
on a), "above"/"below", "next to", "in front of", and "left of"/"right of" as seen by
someone facing ``b``'s front. Descriptions and the resolver both use this one function.
"""

from __future__ import annotations

import numpy as np

from soonav.synth.furnish import Object3D

KINDS = ("on", "under", "above", "below", "in front of", "next to", "left of", "right of")


def _xy_gap(a: Object3D, b: Object3D) -> float:
    gap = np.maximum(0.0, np.maximum(a.lo[:2] - b.hi[:2], b.lo[:2] - a.hi[:2]))
    return float(np.hypot(*gap))


def _z_overlap(a: Object3D, b: Object3D) -> bool:
    return bool(a.lo[2] < b.hi[2] and b.lo[2] < a.hi[2])


def _rests_on(a: Object3D, b: Object3D) -> bool:
    return bool(abs(a.lo[2] - b.hi[2]) < 0.03 and np.all(a.center[:2] >= b.lo[:2]) and np.all(a.center[:2] <= b.hi[:2]))


def relations(a: Object3D, b: Object3D) -> frozenset[str]:
    """The relation kinds that hold for ``a`` with respect to ``b`` (same room assumed)."""
    if a is b:
        return frozenset()
    out = set()
    if _rests_on(a, b):
        out.add("on")
    elif _rests_on(b, a):
        out.add("under")
    else:
        overlap = _xy_gap(a, b) < 0.2
        if overlap and a.lo[2] > b.hi[2] + 0.1:
            out.add("above")
        elif overlap and b.lo[2] > a.hi[2] + 0.1:
            out.add("below")
        elif _z_overlap(a, b) and _xy_gap(a, b) < 0.6:
            out.add("next to")
    if b.facing is not None and _z_overlap(a, b) and not out & {"on", "under"}:
        f = np.array(b.facing)
        side = np.array([-f[1], f[0]])  # the right hand of someone facing b's front
        d = a.center[:2] - b.center[:2]
        depth = float(np.abs(b.half[:2] @ np.abs(f)))
        width = float(np.abs(b.half[:2] @ np.abs(side)))
        along, lateral = float(d @ f), float(d @ side)
        if depth + 0.1 < along < depth + 2.0 and abs(lateral) < width + 0.2:
            out.add("in front of")
        elif abs(along) < depth + 0.8 and width + 0.05 < abs(lateral) < width + 2.0:
            out.add("right of" if lateral > 0 else "left of")
    return frozenset(out)
