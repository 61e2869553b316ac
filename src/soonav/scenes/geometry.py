"""Matterport3D angle conventions: headings, elevations, the 36 views and pixel rays.

Heading is measured from +y turning right (towards +x); z is up. View ``i`` looks at
heading ``(i % 12) * 30`` degrees and elevation ``(i // 12 - 1) * 30`` degrees; a view
image is 640x480 with a 60 degree vertical field of view.
"""

from __future__ import annotations

import math

import numpy as np

TWO_PI = 2.0 * math.pi
VIEW_STEP = math.radians(30.0)
NUM_VIEWS = 36
NUM_HEADINGS = 12
IMAGE_W, IMAGE_H = 640, 480
VFOV = math.radians(60.0)
FOCAL = (IMAGE_H / 2) / math.tan(VFOV / 2)


def heading_elevation(delta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Heading in [0, 2pi) and elevation of direction vector(s) ``delta[..., 3]``."""
    delta = np.asarray(delta, dtype=np.float64)
    dx, dy, dz = delta[..., 0], delta[..., 1], delta[..., 2]
    heading = np.mod(np.arctan2(dx, dy), TWO_PI)
    elevation = np.arctan2(dz, np.hypot(dx, dy))
    return heading, elevation


def view_heading(view: int | np.ndarray) -> np.ndarray:
    """Heading of the centre of view index ``view``."""
    return (np.asarray(view) % NUM_HEADINGS) * VIEW_STEP


def view_elevation(view: int | np.ndarray) -> np.ndarray:
    """Elevation of the centre of view index ``view``."""
    return (np.asarray(view) // NUM_HEADINGS - 1) * VIEW_STEP


def view_index(heading: float | np.ndarray, elevation: float | np.ndarray) -> np.ndarray:
    """The view (0..35) whose centre is nearest to the direction (heading, elevation)."""
    step = np.mod(np.round(np.asarray(heading) / VIEW_STEP), NUM_HEADINGS).astype(np.int64)
    level = np.clip(np.round(np.asarray(elevation) / VIEW_STEP) + 1, 0, 2).astype(np.int64)
    return step + NUM_HEADINGS * level


def wrap_angle(angle: float | np.ndarray) -> np.ndarray:
    """Wrap an angle difference into [-pi, pi)."""
    return np.mod(np.asarray(angle) + math.pi, TWO_PI) - math.pi


def view_basis(heading: float, elevation: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Forward, right and up unit vectors of a camera at (heading, elevation)."""
    sh, ch, se, ce = math.sin(heading), math.cos(heading), math.sin(elevation), math.cos(elevation)
    forward = np.array([sh * ce, ch * ce, se])
    right = np.array([ch, -sh, 0.0])
    up = np.array([-sh * se, -ch * se, ce])
    return forward, right, up


def pixel_to_polar(view: int, u: float | np.ndarray, v: float | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Absolute (heading, elevation) of pixel ``(u, v)`` (u right, v down) in view ``view``."""
    forward, right, up = view_basis(float(view_heading(view)), float(view_elevation(view)))
    u = np.asarray(u, dtype=np.float64)[..., None]
    v = np.asarray(v, dtype=np.float64)[..., None]
    ray = forward + ((u - IMAGE_W / 2) / FOCAL) * right + ((IMAGE_H / 2 - v) / FOCAL) * up
    return heading_elevation(ray)


def polar_to_pixel(view: int, direction: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Project world directions ``[..., 3]`` into view ``view``: (u, v, in_front)."""
    forward, right, up = view_basis(float(view_heading(view)), float(view_elevation(view)))
    direction = np.asarray(direction, dtype=np.float64)
    depth = direction @ forward
    safe = np.where(depth > 1e-9, depth, 1e-9)
    u = IMAGE_W / 2 + FOCAL * (direction @ right) / safe
    v = IMAGE_H / 2 - FOCAL * (direction @ up) / safe
    return u, v, depth > 1e-9


def bbox_to_polar(view: int, bbox: tuple[float, float, float, float]) -> dict[str, tuple[float, float]]:
    """Polar corners and centre of an ``[x, y, w, h]`` box in view ``view`` (paper Fig. 3)."""
    x, y, w, h = (float(t) for t in bbox)
    points = {
        "left_top": (x, y),
        "right_top": (x + w, y),
        "right_bottom": (x + w, y + h),
        "left_bottom": (x, y + h),
        "center": (x + w / 2, y + h / 2),
    }
    out = {}
    for name, (u, v) in points.items():
        hd, el = pixel_to_polar(view, u, v)
        out[name] = (float(hd), float(el))
    return out


def normalise_heading(heading: float | np.ndarray) -> np.ndarray:
    """The evaluator's normalised heading ``h / 2pi`` (no wrap-around applied)."""
    return np.asarray(heading) / TWO_PI


def normalise_elevation(elevation: float | np.ndarray) -> np.ndarray:
    """The evaluator's normalised elevation ``(e + pi) / 2pi``."""
    return (np.asarray(elevation) + math.pi) / TWO_PI


def denormalise_heading(h_norm: float | np.ndarray) -> np.ndarray:
    """Inverse of :func:`normalise_heading`."""
    return np.asarray(h_norm) * TWO_PI


def denormalise_elevation(e_norm: float | np.ndarray) -> np.ndarray:
    """Inverse of :func:`normalise_elevation`."""
    return np.asarray(e_norm) * TWO_PI - math.pi
