import numpy as np
from PIL import Image

from soonav.datasets.episode import Episode, Target
from soonav.scenes.graph import NavGraph
from soonav.viz.trajectories import floor_levels, plot_curves, plot_episode


def two_floor_graph() -> NavGraph:
    pos = [[0, 0, 1.5], [2, 0, 1.5], [2, 2, 4.5], [0, 2, 4.5]]
    return NavGraph.from_edges("h", ["a", "b", "c", "d"], pos, [(0, 1), (1, 2), (2, 3)])


def test_floor_levels_bin_camera_heights():
    assert floor_levels(two_floor_graph()).tolist() == [0, 0, 1, 1]


def test_episode_picture_has_a_panel_per_floor(tmp_path):
    g = two_floor_graph()
    ep = Episode("e", 1, "h", ("a", "b", "c", "d"), "x", (Target("d"),))
    out = plot_episode(g, ep, ["a", "b", "c"], tmp_path / "ep.png")
    img = np.asarray(Image.open(out))
    assert img.shape[1] > 1.5 * img.shape[0]  # two panels side by side
    assert (img[..., 0] > 200).any() and (img[..., 2] > 150).any()


def test_curves_png(tmp_path):
    out = plot_curves({"SR": [(0, 0.1), (100, 0.3)]}, tmp_path / "c.png", ylabel="SR")
    assert out.stat().st_size > 1000
