import json

import pytest

from soonav.datasets.fao import fao_episodes, load_fao_episodes, read_duet_jsonl, read_fao, write_fao
from soonav.datasets.r2r import read_r2r
from soonav.errors import DataError

ANGLE = {"heading": 1.0, "elevation": 0.1}
TRAIN_ITEM = {
    "path": [["s1", "m", "t1"], ["s2", "t2"]],
    "instructions": [["red", "on table", "kitchen", "near hall", "full one"], ["a2", "r2", "g2", "n2", "full two"]],
    "bboxes": [
        {
            "scan": "scanA",
            "image_id": "t1",
            "obj_name": "cup",
            "target": {k: ANGLE for k in ("center", "left_top", "right_top", "right_bottom", "left_bottom")},
        },
        {
            "scan": "scanA",
            "image_id": "t2",
            "obj_name": "cup",
            "target": {k: ANGLE for k in ("center", "left_top", "right_top", "right_bottom", "left_bottom")},
        },
    ],
}


def test_train_layout_expands_groups_times_starts(tmp_path):
    f = tmp_path / "train.json"
    f.write_text(json.dumps([TRAIN_ITEM]))
    (item,) = read_fao(f)
    assert item.scan == "scanA" and item.instr_id == 0 and item.target_viewpoints == {"t1", "t2"}
    eps = fao_episodes([item])
    assert [e.episode_id for e in eps] == ["0_0_0", "0_0_1", "0_1_0", "0_1_1"]
    assert eps[2].instruction == "full two" and eps[2].part("region") == "g2" and eps[1].start == "s2"
    assert eps[0].targets[0].polygon[0] == (1.0, 0.1)
    write_fao([item], tmp_path / "again.json")
    assert read_fao(tmp_path / "again.json") == [item]


def test_test_layout_has_flat_instruction_and_start_only_paths(tmp_path):
    f = tmp_path / "test.json"
    f.write_text(
        json.dumps(
            [
                {
                    "instr_id": 5,
                    "scan": "s",
                    "path": [["a"], ["b"]],
                    "bboxes": [],
                    "instructions": ["at", "rel", "reg", "nb", "full"],
                }
            ]
        )
    )
    eps = load_fao_episodes(f)
    assert [e.episode_id for e in eps] == ["5_0", "5_1"] and eps[1].path == ("b",) and eps[0].targets == ()


def test_duet_jsonl_layout(tmp_path):
    f = tmp_path / "val_enc.jsonl"
    lines = [
        {
            "path_id": "12-0",
            "scan": "s",
            "path": ["a", "b"],
            "instructions": [{"full": "F", "attr": "A", "relation": "R", "region": "G", "nb_region": "N"}],
        },
        {
            "path_id": "12-1",
            "scan": "s",
            "path": ["c", "b"],
            "instructions": [{"full": "F", "attr": "A", "relation": "R", "region": "G", "nb_region": "N"}],
        },
    ]
    f.write_text("\n".join(json.dumps(x) for x in lines) + "\n")
    eps = read_duet_jsonl(f)
    assert [(e.item_id, e.start_index, e.start) for e in eps] == [(12, 0, "a"), (12, 1, "c")]
    assert eps[0].parts == ("A", "R", "G", "N", "F")


@pytest.mark.parametrize(
    "raw, message",
    [
        ({"path": [["a"]], "instructions": ["1", "2", "3", "4", "5"]}, "item 0: field 'scan'"),
        ({"scan": "s", "path": [], "instructions": ["1", "2", "3", "4", "5"]}, "item 0: field 'path'"),
        ({"scan": "s", "path": [["a"]], "instructions": ["only two", "x"]}, "item 0: field 'instructions'"),
        (
            {
                "scan": "s",
                "path": [["a"]],
                "instructions": ["1", "2", "3", "4", "5"],
                "bboxes": [{"image_id": "a", "target": {"center": {"heading": "x"}}}],
            },
            "field 'bboxes.target.center'",
        ),
    ],
)
def test_bad_items_name_file_item_and_field(tmp_path, raw, message):
    f = tmp_path / "bad.json"
    f.write_text(json.dumps([raw]))
    with pytest.raises(DataError, match=message):
        read_fao(f)


def test_r2r_and_reverie_items(tmp_path):
    f = tmp_path / "R2R_x.json"
    f.write_text(
        json.dumps([{"scan": "s", "path_id": 3, "path": ["a", "b"], "heading": 1.5, "instructions": ["x", "y"]}])
    )
    eps = read_r2r(f)
    assert [e.episode_id for e in eps] == ["3_0", "3_1"] and eps[0].kind == "r2r" and eps[0].target_viewpoints == {"b"}
    g = tmp_path / "REVERIE_x.json"
    g.write_text(
        json.dumps([{"id": "4_9", "scan": "s", "path_id": 4, "objId": 9, "path": ["a", "b"], "instructions": ["x"]}])
    )
    (ep,) = read_r2r(g, targets=lambda scan, obj: ())
    assert ep.kind == "reverie" and ep.episode_id == "4_9_0"
