import math

import numpy as np
import pytest

from soonav.scenes import geometry as g


def test_heading_is_measured_from_plus_y_turning_towards_plus_x():
    h, e = g.heading_elevation(np.array([[0, 1, 0], [1, 0, 0], [0, -1, 0], [-1, 0, 0], [0, 1, 1]]))
    assert np.allclose(h, [0, math.pi / 2, math.pi, 3 * math.pi / 2, 0])
    assert np.allclose(e, [0, 0, 0, 0, math.pi / 4])


def test_view_index_layout():
    assert g.view_index(0.0, -math.radians(30)) == 0
    assert g.view_index(math.radians(30), 0.0) == 13
    assert g.view_index(math.radians(359), math.radians(40)) == 24  # wraps to heading step 0, level 2
    assert g.view_index(math.radians(44), 0.0) == 13
    assert g.view_index(math.radians(46), 0.0) == 14
    assert float(g.view_heading(14)) == pytest.approx(math.radians(60))
    assert float(g.view_elevation(30)) == pytest.approx(math.radians(30))


def test_pixel_centre_is_view_direction_and_edges_span_the_fov():
    for view in (0, 13, 35):
        h, e = g.pixel_to_polar(view, 320, 240)
        assert float(h) == pytest.approx(float(g.view_heading(view)) % (2 * math.pi))
        assert float(e) == pytest.approx(float(g.view_elevation(view)))
    _, top = g.pixel_to_polar(12, 320, 0)
    assert float(top) == pytest.approx(math.radians(30))  # 60 degree vertical FOV
    right, _ = g.pixel_to_polar(12, 640, 240)
    assert float(right) == pytest.approx(math.atan(320 / g.FOCAL))  # u to the right turns right


def test_polar_to_pixel_inverts_pixel_to_polar():
    u, v = np.array([10.0, 320.0, 600.0]), np.array([30.0, 240.0, 470.0])
    h, e = g.pixel_to_polar(20, u, v)
    direction = np.stack([np.sin(h) * np.cos(e), np.cos(h) * np.cos(e), np.sin(e)], axis=-1)
    u2, v2, front = g.polar_to_pixel(20, direction)
    assert front.all() and np.allclose(u2, u) and np.allclose(v2, v)


def test_normalisation_round_trip():
    assert float(g.normalise_heading(math.pi)) == pytest.approx(0.5)
    assert float(g.normalise_elevation(0.0)) == pytest.approx(0.5)
    assert float(g.denormalise_elevation(g.normalise_elevation(-0.3))) == pytest.approx(-0.3)
