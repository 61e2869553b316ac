"""Projecting 3-D object boxes into the 36 panorama views (REVERIE ``bbox2d``)."""

from __future__ import annotations

import math

import numpy as np

from soonav.scenes.geometry import IMAGE_H, IMAGE_W, NUM_VIEWS, polar_to_pixel
from soonav.scenes.objects import ObjectView

MIN_BOX = 3  # pixels: smaller clipped boxes do not count as visible


def project_boxes(camera: np.ndarray, corners: np.ndarray) -> list[tuple[tuple[int, ...], tuple[tuple[int, ...], ...]]]:
    """Visible views and ``[x, y, w, h]`` boxes of each object's corners ``[n, 8, 3]`` from ``camera``.

    A view counts when every corner is in front of the camera and the box, clipped to
    640x480, is at least a few pixels wide and high.
    """
    rel = np.asarray(corners, dtype=np.float64) - np.asarray(camera, dtype=np.float64)
    n = rel.shape[0]
    views: list[list[int]] = [[] for _ in range(n)]
    boxes: list[list[tuple[int, ...]]] = [[] for _ in range(n)]
    for view in range(NUM_VIEWS):
        u, v, front = polar_to_pixel(view, rel)
        ok = front.all(axis=1)
        if not ok.any():
            continue
        x0 = np.clip(u.min(axis=1), 0, IMAGE_W)
        x1 = np.clip(u.max(axis=1), 0, IMAGE_W)
        y0 = np.clip(v.min(axis=1), 0, IMAGE_H)
        y1 = np.clip(v.max(axis=1), 0, IMAGE_H)
        ok &= (x1 - x0 >= MIN_BOX) & (y1 - y0 >= MIN_BOX)
        for k in np.flatnonzero(ok):
            bx, by = math.floor(x0[k]), math.floor(y0[k])
            views[k].append(view)
            boxes[k].append((bx, by, math.ceil(x1[k]) - bx, math.ceil(y1[k]) - by))
    return [(tuple(views[k]), tuple(boxes[k])) for k in range(n)]


def object_views(camera: np.ndarray, objects: list, ids: list[int]) -> dict[str, ObjectView]:
    """The ObjectView of each object (by list index in ``ids``) that shows in some view."""
    if not ids:
        return {}
    corners = np.stack([objects[k].corners() for k in ids])
    out = {}
    for k, (views, boxes) in zip(ids, project_boxes(camera, corners)):
        if views:
            obj = objects[k]
            out[obj.obj_id] = ObjectView(obj.obj_id, obj.name, views, boxes, dict(obj.attributes))  # type: ignore[arg-type]
    return out
