"""Dataset statistics and Figure 5: a hand-made FAO file with known numbers, and the real SOON test file."""

from __future__ import annotations

import argparse
import json

import pytest
from conftest import line_graph

from soonav.datasets import command
from soonav.datasets.fao import read_fao
from soonav.datasets.stats import dataset_stats, format_stats_table, words
from soonav.scenes.mp3d import GraphStore
from soonav.viz.dataset_figures import plot_dataset_figures

BOX = {
    k: {"heading": 0.1, "elevation": 0.0} for k in ("center", "left_top", "right_top", "right_bottom", "left_bottom")
}


def _bbox(vp: str) -> dict:
    return {"scan": "line", "image_id": vp, "obj_name": "chair", "target": BOX}


HAND = [
    {  # 2 starts with full paths on the 1 m line v0..v4, target v3
        "instr_id": 1,
        "scan": "line",
        "path": [["v0", "v1", "v2", "v3"], ["v4", "v3"]],
        "instructions": [
            "red chair",  # 2
            "next to the big table",  # 5
            "in the kitchen",  # 3
            "",  # 0
            "A red chair next to the big table in the kitchen.",  # 11
        ],
        "bboxes": [_bbox("v3")],
    },
    {  # 1 start without a path (test layout), 2 groups, targets v0 and v4: nearest from v1 is v0
        "instr_id": 2,
        "scan": "line",
        "path": [["v1"]],
        "instructions": [
            ["big", "", "", "near a door", "The big lamp near a door."],  # 1, 0, 0, 3, 6
            ["", "", "", "", "Lamp"],  # full 1
        ],
        "bboxes": [_bbox("v4"), _bbox("v0")],
    },
]


@pytest.fixture
def hand_items(tmp_path):
    path = tmp_path / "hand.json"
    path.write_text(json.dumps(HAND))
    return read_fao(path)


def test_words_tokenise_lowercase_alphanumerics():
    assert words("A red chair, next to the TV's stand (2nd floor).") == [
        "a", "red", "chair", "next", "to", "the", "tv's", "stand", "2nd", "floor",
    ]  # fmt: skip


def test_hand_made_file_gives_exact_numbers(hand_items):
    s = dataset_stats(hand_items, {"line": line_graph()})
    assert (s["items"], s["instructions"], s["episodes"], s["scans"]) == (2, 3, 4, 1)
    # a red chair next to the big table in kitchen + lamp near door
    assert s["vocabulary"] == 13
    w = s["words_per_instruction"]
    assert (w["n"], w["mean"], w["median"], w["min"], w["max"]) == (3, 6.0, 6.0, 1.0, 11.0)
    assert w["hist"] == [[1.0, 1], [6.0, 1], [11.0, 1]]
    assert s["words_per_part"] == pytest.approx(
        {"attributes": 1.0, "relations": 5 / 3, "region": 1.0, "nearby_region": 1.0, "full": 6.0}
    )
    assert s["part_word_share"] == pytest.approx(
        {"attributes": 3 / 14, "relations": 5 / 14, "region": 3 / 14, "nearby_region": 3 / 14}
    )
    assert s["targets_per_object"]["mean"] == 1.5
    # hops: paths 3 and 1, then v1 -> nearest target v0: 1
    assert s["hops"]["hist"] == [[1.0, 2], [3.0, 1]]
    assert s["hops"]["mean"] == pytest.approx(5 / 3)
    assert s["length_m"]["mean"] == pytest.approx(5 / 3) and s["length_m"]["max"] == pytest.approx(3.0)
    assert s["start_distance_m"]["hist"] == [[1.0, 2], [3.0, 1]]
    assert s["trajectory_source"] == "nearest target + paths"


def test_without_graphs_only_path_hops_are_known(hand_items):
    s = dataset_stats(hand_items)
    assert s["hops"]["hist"] == [[1.0, 1], [3.0, 1]]
    assert s["length_m"] is None and s["start_distance_m"] is None
    assert s["trajectory_source"] == "paths"


def test_table_and_figures(hand_items, tmp_path):
    stats = {"hand": dataset_stats(hand_items, {"line": line_graph()}), "bare": dataset_stats(hand_items[1:])}
    table = format_stats_table(stats)
    lines = table.splitlines()
    assert "hand" in lines[0] and "bare" in lines[0]
    assert any(line.startswith("vocabulary") and line.split()[1:] == ["13", "6"] for line in lines)
    paths = plot_dataset_figures(stats, tmp_path / "figs")
    assert [p.name for p in paths] == [
        "figure5.png", "figure5_word_counts.png", "figure5_hops.png", "figure5_part_shares.png",
    ]  # fmt: skip
    for p in paths:
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not [p for p in (tmp_path / "figs").iterdir() if p.name.startswith(".")]


def test_real_soon_test_file(real_data):
    items = read_fao(real_data / "SOON" / "test.json")
    s = dataset_stats(items, GraphStore(real_data / "mp3d" / "connectivity"))
    assert (s["items"], s["instructions"], s["episodes"], s["scans"]) == (845, 845, 8450, 14)
    parts = s["words_per_part"]
    assert 4 < parts["attributes"] < 7 and 9 < parts["relations"] < 13 and 30 < parts["full"] < 40
    assert parts["attributes"] < parts["region"] < parts["relations"] < parts["nearby_region"] < parts["full"]
    assert s["hops"] is None and s["targets_per_object"] is None  # ground truth withheld
    assert s["vocabulary"] > 500


def test_stats_command_writes_table_json_and_figures(real_data, tmp_path, capsys):
    parser = argparse.ArgumentParser()
    command.register(parser.add_subparsers())
    args = parser.parse_args(["stats", str(real_data / "SOON" / "test.json"), "--out", str(tmp_path / "out")])
    assert args.func(args) == 0
    printed = capsys.readouterr().out
    assert "SOON/test" in printed and "845" in printed
    saved = json.loads((tmp_path / "out" / "stats.json").read_text())
    assert saved["SOON/test"]["items"] == 845
    assert saved["SOON/test"]["connectivity"].endswith("connectivity")
    assert (tmp_path / "out" / "figure5.png").exists() and (tmp_path / "out" / "stats.txt").exists()
