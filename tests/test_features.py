"""View features: TSV and HDF5 round trips and errors; object-semantic features on real BBox files."""

from __future__ import annotations

import json

import numpy as np
import pytest

from soonav.errors import DataError
from soonav.features import ViewFeatures, ZeroFeatures, make_features
from soonav.features.hdf5 import Hdf5Features, write_hdf5
from soonav.features.objects import (
    UNKNOWN,
    CategoryVocab,
    ObjectSemanticFeatures,
    ObjectVocabularies,
    load_category_mapping,
    normalise_name,
)
from soonav.features.tsv import TsvFeatures, write_tsv
from soonav.scenes.objects import ObjectStore

AREA = 640.0 * 480.0


def _rows(dim: int, n: int = 3) -> dict[tuple[str, str], np.ndarray]:
    rng = np.random.default_rng(0)
    return {("scanA", f"vp{i}"): rng.standard_normal((36, dim)).astype(np.float32) for i in range(n)}


# --- TSV ---------------------------------------------------------------------------------
def test_tsv_round_trip_2048(tmp_path):
    rows = _rows(2048, 2)
    path = tmp_path / "ResNet-152-imagenet.tsv"
    write_tsv(path, rows)
    feats = TsvFeatures(path)
    assert isinstance(feats, ViewFeatures) and feats.dim == 2048
    for (scan, vp), want in rows.items():
        got = feats(scan, vp)
        assert got.dtype == np.float32 and got.shape == (36, 2048)
        np.testing.assert_array_equal(got, want)
    assert sorted(feats.keys()) == ["scanA_vp0", "scanA_vp1"]
    assert feats("scanA", "vp0") is feats("scanA", "vp0")  # cached


def test_tsv_header_row_is_allowed(tmp_path):
    rows = _rows(8, 1)
    path = tmp_path / "f.tsv"
    write_tsv(path, rows)
    path.write_text("scanId\tviewpointId\timage_w\timage_h\tvfov\tfeatures\n" + path.read_text())
    np.testing.assert_array_equal(TsvFeatures(path, dim=8)("scanA", "vp0"), rows[("scanA", "vp0")])


def test_tsv_errors_name_file_and_key(tmp_path):
    path = tmp_path / "f.tsv"
    rows = _rows(8, 1)
    rows[("scanA", "bad")] = np.full((36, 8), np.nan, dtype=np.float32)
    write_tsv(path, rows)
    with pytest.raises(DataError, match=r"f\.tsv.*scanA_missing.*no features"):
        TsvFeatures(path, dim=8)("scanA", "missing")
    with pytest.raises(DataError, match=r"f\.tsv.*scanA_vp0.*36x16"):
        TsvFeatures(path, dim=16)("scanA", "vp0")
    with pytest.raises(DataError, match=r"f\.tsv.*scanA_bad.*non-finite"):
        TsvFeatures(path, dim=8)("scanA", "bad")
    with pytest.raises(DataError, match="not found"):
        TsvFeatures(tmp_path / "nope.tsv")
    broken = tmp_path / "b.tsv"
    broken.write_text("scanA\tvp0\t640\t480\t60\t@@@not base64@@@\n")
    with pytest.raises(DataError, match=r"b\.tsv.*scanA_vp0.*base64"):
        TsvFeatures(broken, dim=8)("scanA", "vp0")


# --- HDF5 --------------------------------------------------------------------------------
def test_hdf5_round_trip_infers_dim(tmp_path):
    rows = _rows(768)
    path = tmp_path / "vit.hdf5"
    write_hdf5(path, rows)
    feats = Hdf5Features(path)
    assert feats.dim == 768
    for (scan, vp), want in rows.items():
        np.testing.assert_array_equal(feats(scan, vp), want)


def test_hdf5_errors_name_file_and_key(tmp_path):
    path = tmp_path / "f.h5"
    rows = _rows(4, 1)
    rows[("scanA", "short")] = np.zeros((35, 4), dtype=np.float32)
    rows[("scanA", "inf")] = np.full((36, 4), np.inf, dtype=np.float32)
    write_hdf5(path, rows)
    feats = Hdf5Features(path, dim=4)
    with pytest.raises(DataError, match=r"f\.h5.*scanA_nope.*no features"):
        feats("scanA", "nope")
    with pytest.raises(DataError, match=r"f\.h5.*scanA_short.*\[36, 4\].*\[35, 4\]"):
        feats("scanA", "short")
    with pytest.raises(DataError, match=r"f\.h5.*scanA_inf.*non-finite"):
        feats("scanA", "inf")
    with pytest.raises(DataError, match=r"f\.h5.*scanA_vp0.*\[36, 5\]"):
        Hdf5Features(path, dim=5)("scanA", "vp0")


def test_make_features_kinds(tmp_path):
    write_hdf5(tmp_path / "f.h5", _rows(4, 1))
    write_tsv(tmp_path / "f.tsv", _rows(4, 1))
    assert make_features("hdf5", tmp_path / "f.h5").dim == 4
    assert make_features("tsv", tmp_path / "f.tsv", dim=4)("scanA", "vp0").shape == (36, 4)
    z = make_features("zero", dim=3)
    assert isinstance(z, ZeroFeatures) and not z("s", "v").any()
    with pytest.raises(DataError, match="unknown feature kind"):
        make_features("resnet", tmp_path)


# --- object-semantic ---------------------------------------------------------------------
def test_category_vocab_unknown_slot_and_mapping():
    vocab = CategoryVocab.build(["chair", "dining#chair", "chair", "lamp", "rare"], min_count=2)
    assert vocab.names == (UNKNOWN, "chair")
    assert vocab.index("chair") == 1 and vocab.index("lamp") == 0 and vocab.index("never seen") == 0
    mapped = CategoryVocab.build(
        ["dining#chair", "sofa#chair", "lamp"], mapping={"dining chair": "chair", "sofa chair": "chair"}
    )
    assert mapped.names == (UNKNOWN, "chair") and mapped.index("lamp") == 0
    assert CategoryVocab.from_json(mapped.to_json()) == mapped
    assert normalise_name(" Kitchen#Cabinet ") == "kitchen cabinet"


def _write_bbox(folder, scan, vp, objects):
    folder.mkdir(exist_ok=True)
    (folder / f"{scan}_{vp}.json").write_text(json.dumps({vp: objects}))


def test_object_features_with_attributes_by_hand(tmp_path):
    bbox = tmp_path / "BBox"
    chair = {
        "name": "chair",
        "visible_pos": [3, 4],
        "bbox2d": [[0, 0, 64, 48], [10, 10, 320, 240]],
        "attributes": {"color": "brown", "material": "wooden"},
    }
    table = {"name": "table", "visible_pos": [4], "bbox2d": [[0, 0, 640, 480]], "attributes": {"color": "white"}}
    hidden = {"name": "table", "visible_pos": [], "bbox2d": []}
    _write_bbox(bbox, "train", "a", {"1": chair, "2": table, "3": hidden})
    _write_bbox(
        bbox,
        "other",
        "b",
        {"9": {"name": "sofa", "visible_pos": [0], "bbox2d": [[0, 0, 320, 480]], "attributes": {"color": "blue"}}},
    )
    store = ObjectStore(bbox)
    feats = ObjectSemanticFeatures.from_scans(store, ["train"], min_count=1)
    vocab = feats.vocab
    assert vocab.categories.names == (UNKNOWN, "chair", "table")
    assert set(vocab.attributes) == {"color", "material"}
    assert feats.dim == 3 + len(vocab.attributes["color"]) + len(vocab.attributes["material"]) == 3 + 3 + 2
    f = feats("train", "a")
    color0 = 3
    material0 = color0 + len(vocab.attributes["color"])
    want = np.zeros((36, feats.dim), np.float32)
    want[3, 1] = 64 * 48 / AREA
    want[4, 1] = 320 * 240 / AREA
    want[4, 2] = 1.0
    brown, white = vocab.attributes["color"].index("brown"), vocab.attributes["color"].index("white")
    want[3, color0 + brown] = 64 * 48 / AREA
    want[4, color0 + brown] = 320 * 240 / AREA
    want[4, color0 + white] = 1.0
    wooden = vocab.attributes["material"].index("wooden")
    want[3, material0 + wooden] = 64 * 48 / AREA
    want[4, material0 + wooden] = 320 * 240 / AREA
    np.testing.assert_allclose(f, want, rtol=1e-6)
    # an unseen category and an unseen colour go to the unknown slots
    g = feats("other", "b")
    assert g[0, 0] == pytest.approx(0.5) and g[0, color0] == pytest.approx(0.5) and g.sum() == pytest.approx(1.0)
    assert not feats("train", "no-such-viewpoint").any()
    path = tmp_path / "vocab.json"
    vocab.write(path)
    assert ObjectVocabularies.read(path) == vocab
    # what each channel stands for, in channel order (the unknown slots stand for no word)
    words = feats.channel_words()
    assert len(words) == feats.dim
    assert words[:3] == [("category", ""), ("category", "chair"), ("category", "table")]
    assert words[color0 + brown] == ("color", "brown") and words[material0 + wooden] == ("material", "wooden")
    assert words[color0] == ("color", "") and words[material0] == ("material", "")


def _split(real_data, name):
    return (real_data / "mp3d" / "splits" / f"scenes_{name}.txt").read_text().split()


@pytest.mark.realdata
def test_object_features_on_real_bbox_files(real_data):
    store = ObjectStore(real_data / "REVERIE" / "BBox")
    feats = ObjectSemanticFeatures.from_scans(store, _split(real_data, "train"))
    assert not feats.vocab.attributes  # REVERIE objects carry no attributes
    scan, vp = "17DRP5sb8fy", "00ebbf3782c64d74aaf7dd39cd561175"
    raw = json.loads((real_data / "REVERIE" / "BBox" / f"{scan}_{vp}.json").read_text())[vp]
    want = np.zeros((36, feats.dim))
    for obj in raw.values():
        for view, (_x, _y, w, h) in zip(obj["visible_pos"], obj["bbox2d"]):
            want[view, feats.vocab.categories.index(obj["name"])] += w * h / AREA
    got = feats(scan, vp)
    np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-7)
    mirror = feats.vocab.categories.index("mirror")
    assert mirror > 0 and got[1, mirror] >= 44 * 85 / AREA - 1e-6  # the file's first mirror box
    # a test-split house: names unseen in training land in slot 0, everything is finite
    test_scan = _split(real_data, "test")[0]
    vps = sorted(store.get(test_scan).by_viewpoint)[:20]
    stack = feats.scan_array(test_scan, vps)
    assert stack.shape == (20, 36, feats.dim) and np.isfinite(stack).all() and (stack >= 0).all()


@pytest.mark.realdata
def test_object_features_mpcat40_mapping(real_data):
    mapping = load_category_mapping(real_data / "mp3d" / "metadata" / "category_mapping.tsv")
    assert mapping["dining chair"] == "chair"
    store = ObjectStore(real_data / "REVERIE" / "BBox")
    feats = ObjectSemanticFeatures.from_scans(store, _split(real_data, "train")[:10], mapping, min_count=1)
    assert len(feats.vocab.categories) <= 42 and "chair" in feats.vocab.categories.names
    assert feats.vocab.categories.index("dining#chair") == feats.vocab.categories.index("chair")
    with pytest.raises(DataError, match="needs columns"):
        load_category_mapping(real_data / "mp3d" / "metadata" / "category_mapping.tsv", column="nope")
