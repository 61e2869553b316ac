"""Perception: object layer (triangulation, depth), projection, sightings, rooms, detector, stats."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from soonav.config import ConfigError, RunConfig, apply_overrides
from soonav.datasets.stats import perception_stats
from soonav.features.detector import (
    ATTRIBUTE_ERROR,
    CONFUSION,
    FALSE_POSITIVES,
    NoisyDetector,
    Seen,
    last_word_group,
    recall,
)
from soonav.scenes.graph import NavGraph
from soonav.scenes.object_layer import (
    ObjectLayer,
    PlacedObject,
    box_ray,
    object_rays,
    place_by_depth,
    triangulate,
)
from soonav.scenes.objects import ObjectIndex, ObjectView
from soonav.scenes.projection import box_corners, project_boxes
from soonav.scenes.rooms import ROOM_CODES, fill_rooms
from soonav.scenes.sightings import scan_sightings

CENTRE = np.array([1.0, 3.0, 1.0])
HALF = np.array([0.3, 0.3, 0.4])


def _graph(points: list[tuple[float, float, float]]) -> NavGraph:
    n = len(points)
    return NavGraph.from_edges("s", [f"v{i}" for i in range(n)], np.array(points), [(i, i + 1) for i in range(n - 1)])


def _index(graph: NavGraph, seeing: list[int]) -> ObjectIndex:
    by_vp: dict[str, dict[str, ObjectView]] = {vp: {} for vp in graph.viewpoints}
    for k in seeing:
        views, boxes = project_boxes(graph.positions[k], box_corners(CENTRE, HALF)[None])[0]
        by_vp[graph.viewpoints[k]]["o1"] = ObjectView("o1", "chair", views, boxes)  # type: ignore[arg-type]
    return ObjectIndex("s", by_vp)


def test_triangulation_recovers_an_object_seen_from_known_viewpoints() -> None:
    graph = _graph([(0.0, 0.0, 1.5), (2.5, 0.5, 1.5), (-1.0, 1.5, 1.5)])
    index = _index(graph, [0, 1, 2])
    found = triangulate(object_rays(index, graph, "o1"))
    assert found is not None
    # box centres are not the projected 3-D centre (perspective), so the rays meet within a few cm of each
    # other and within ~10 cm of the centre
    assert np.linalg.norm(found.center - CENTRE) < 0.12
    assert found.miss < 0.05
    assert 0.5 < found.width < 1.2 and 0.6 < found.height < 1.3  # about the 0.6 x 0.8 m box, as seen


def test_single_view_depth_from_the_category_size() -> None:
    graph = _graph([(0.0, 0.0, 1.5), (2.5, 0.5, 1.5)])
    index = _index(graph, [0, 1])
    rays = object_rays(index, graph, "o1")
    found = triangulate(rays)
    assert found is not None
    for ray in rays:
        est = place_by_depth(ray, found.width, found.height)
        true = np.linalg.norm(CENTRE - ray.origin)
        assert abs(np.linalg.norm(est - ray.origin) - true) < 0.1 * true


def test_a_box_shrinks_with_distance() -> None:
    areas = []
    for d in (2.0, 4.0, 8.0):
        views, boxes = project_boxes(np.array([1.0, 3.0 - d, 1.0]), box_corners(CENTRE, HALF)[None])[0]
        assert views
        areas.append(max(b[2] * b[3] for b in boxes))
    assert areas[0] > areas[1] > areas[2]
    assert 2.5 < areas[1] / areas[2] < 5.5  # about 1 / d^2


def test_box_ray_follows_the_spec_geometry() -> None:
    ray = box_ray(np.zeros(3), 13, (300.0, 220.0, 40.0, 40.0))  # view 13: heading 30 deg at the horizon
    assert np.allclose(ray.direction, [np.sin(np.pi / 6), np.cos(np.pi / 6), 0.0], atol=1e-9)


def test_sightings_need_line_of_sight_and_range() -> None:
    points = [(1.0, 3.0 - d, 1.5) for d in (1.5, 3.0, 6.0, 12.0)] + [(5.0, 3.0, 1.5)]
    graph = _graph(points)
    index = _index(graph, [0])  # annotated from v0 only
    layer = ObjectLayer("s", {"o1": PlacedObject("o1", "chair", tuple(CENTRE), tuple(HALF), "triangulated")})  # type: ignore[arg-type]
    visible = np.eye(5, dtype=bool)
    visible[0, [1, 2, 3]] = visible[[1, 2, 3], 0] = True  # v4 has no line of sight
    seen = scan_sightings(layer, index, graph, visible, sight_range=8.0).by_object["o1"]
    assert sorted(seen) == ["v0", "v1", "v2"]  # v3 is 12 m away, v4 is not in view
    area = [max(b[2] * b[3] for b in seen[v].boxes) for v in ("v0", "v1", "v2")]
    assert area[0] > area[1] > area[2] and seen["v2"].distance == pytest.approx(6.0, abs=0.6)
    seen_from = PlacedObject("o1", "chair", tuple(CENTRE), tuple(HALF), "generated", seen_from=("v4",))  # type: ignore[arg-type]
    only = scan_sightings(ObjectLayer("s", {"o1": seen_from}), index, graph, visible).by_object["o1"]
    assert sorted(only) == ["v4"]  # the layer's own line of sight wins over the graph's flags


def test_fill_rooms_takes_the_nearest_labelled_viewpoint() -> None:
    graph = _graph([(0.0, float(i), 1.5) for i in range(5)])
    rooms = fill_rooms(graph, {"v0": "kitchen", "v4": "bedroom"})
    assert (rooms["v0"], rooms["v1"], rooms["v3"], rooms["v4"]) == ("kitchen", "kitchen", "bedroom", "bedroom")
    assert rooms["v2"] in ("kitchen", "bedroom") and fill_rooms(graph, {}) == {}


def _detector(seed: int = 0) -> NoisyDetector:
    names = ["chair", "dining chair", "office chair", "table", "lamp"]
    return NoisyDetector(last_word_group(), names, {"color": ["red", "blue", "green"]}, seed)


def _many(area: float, n: int = 4000) -> list[Seen]:
    side = float(np.sqrt(area))
    return [Seen("chair", {"color": "red"}, (k % 36,), ((10.0, 10.0, side, side),)) for k in range(n)]


def test_detector_is_seeded() -> None:
    seen = _many(64.0**2, 50)
    a = _detector(0)("s", "v", seen, ["chair"])
    assert a == _detector(0)("s", "v", seen, ["chair"])
    assert a != _detector(1)("s", "v", seen, ["chair"])
    assert a != _detector(0)("s", "w", seen, ["chair"])


def test_detector_rates_are_as_configured() -> None:
    det = _detector()
    for area in (16.0**2, 64.0**2, 192.0**2):
        out = [d for d in det("s", "v", _many(area), ["table"]) if d.name != "table" or d.attributes]
        assert len(out) / 4000 == pytest.approx(float(recall(area)), abs=0.03)
    out = det("s", "v", _many(192.0**2), ["table"])
    true = [d for d in out if d.attributes]
    assert np.mean([d.name != "chair" for d in true]) == pytest.approx(CONFUSION, abs=0.02)
    assert {d.name for d in true} <= {"chair", "dining chair", "office chair"}  # confusions stay in the group
    assert np.mean([d.attributes["color"] != "red" for d in true]) == pytest.approx(ATTRIBUTE_ERROR, abs=0.03)
    assert (len(out) - len(true)) / len(true) == pytest.approx(FALSE_POSITIVES, abs=0.04)
    assert recall(4.0) < recall(256.0) < recall(4096.0) < recall(36864.0)  # falls with box size (and distance)


def test_feature_config_checks_the_perception_fields() -> None:
    config = RunConfig()
    apply_overrides(config, ["features.detector=noisy", "features.sight_range=10"])
    assert config.features.detector == "noisy" and config.features.sight_range == 10.0
    with pytest.raises(ConfigError, match="features.detector"):
        apply_overrides(RunConfig(), ["features.detector=yolo"])
    with pytest.raises(ConfigError, match="features.sight_range"):
        apply_overrides(RunConfig(), ["features.sight_range=0"])


@pytest.fixture(scope="module")
def synth(tmp_path_factory):
    import os

    import soonav

    old = os.environ.get("SOONAV_CACHE")
    os.environ["SOONAV_CACHE"] = str(tmp_path_factory.mktemp("cache"))
    try:
        yield soonav.Benchmark.open("fao-synth", preset="tiny")
    finally:
        if old is None:
            os.environ.pop("SOONAV_CACHE", None)
        else:
            os.environ["SOONAV_CACHE"] = old


def test_sightings_reach_the_features_and_leave_the_targets(synth) -> None:
    from soonav.config import FeatureConfig

    features = synth.features(FeatureConfig(detector="oracle"))
    noisy = synth.features()  # the default: the noisy detector
    assert noisy.perception.detector is not None and features.perception.detector is None
    ratios, off_target = [], 0
    for item in synth.items("test"):
        obj = item.targets[0].obj_id
        seen = synth.sightings(item.scan, obj)
        targets = set(item.target_viewpoints)
        assert targets == set(synth.annotated_sightings(item.scan, obj))  # targets as annotated
        assert targets <= set(seen)
        ratios.append(len(seen) / len(targets))
        name = synth.object_layers.get(item.scan).objects[obj].name
        channel = features.vocab.categories.index(name)
        for vp, s in seen.items():
            x = features(item.scan, vp)
            for view, box in zip(s.views, s.boxes):
                assert x[view, channel] >= box[2] * box[3] / (640 * 480) - 1e-6  # the oracle shows the box
            off_target += vp not in targets
    assert off_target > 0 and np.mean(ratios) > 1.5


def test_room_channels_are_the_viewpoints_rooms(synth) -> None:
    features = synth.features()
    words = features.channel_words()
    assert ("room", "bedroom") in words and ("room_view", "kitchen") in words
    item = synth.items("test")[0]
    rooms = json.loads((synth.root / "rooms" / f"{item.scan}.json").read_text())
    vp = sorted(item.target_viewpoints)[0]
    x = features(item.scan, vp)
    block = [i for i, (b, _) in enumerate(words) if b == "room"]
    assert np.all(x[:, block].sum(axis=1) == 1.0)
    assert words[block[0] + int(np.argmax(x[0, block]))][1] == rooms[vp]


def test_the_layer_file_is_the_generators_boxes(synth) -> None:
    scan = synth.scans("test")[0]
    layer = ObjectLayer.read(Path(synth.root) / "objects" / f"{scan}.json")
    assert layer.objects and all(o.method == "generated" and o.seen_from for o in layer.objects.values())


def test_stats_report_sightings_against_targets(synth) -> None:
    from soonav.scenes.sightings import SightingStore

    items = synth.items("test")
    stats = perception_stats(items, synth.object_store, SightingStore(synth.object_layers, synth.graphs))
    assert stats["annotations"]["sighting_viewpoints_per_target_viewpoint"] == 1.0
    after = stats["sightings"]
    assert after["sighting_viewpoints_per_target_viewpoint"] > 1.5
    assert after["target_share_of_category_viewpoints"] < stats["annotations"]["target_share_of_category_viewpoints"]
    assert after["box_area_elsewhere"] < after["box_area_at_targets"]


def test_sighting_store_keeps_the_scans_used_last(synth) -> None:
    from soonav.scenes.sightings import SightingStore

    scans = sorted({*synth.scans("train"), *synth.scans("test")})[:3]
    assert len(scans) == 3
    kept, every = (
        SightingStore(synth.object_layers, synth.graphs, keep=2),
        SightingStore(synth.object_layers, synth.graphs, keep=None),
    )
    first = kept.get(scans[0])
    assert kept.get(scans[0]) is first  # kept
    kept.get(scans[1])
    kept.get(scans[0])  # used last: kept over scans[1]
    kept.get(scans[2])
    assert list(kept._scans) == [scans[0], scans[2]]
    again = kept.get(scans[1])  # evicted: computed anew, the same sightings
    assert again is not every.get(scans[1]) and again.by_object == every.get(scans[1]).by_object
    for scan in scans:
        every.get(scan)
    assert len(every._scans) == 3


@pytest.mark.realdata
def test_room_codes_are_inferred_from_objects_and_words(real_data: Path, real_graphs) -> None:
    from soonav.scenes.objects import ObjectStore
    from soonav.scenes.rooms import code_objects, fallback_accuracy, infer_code_names, read_region_labels

    labels = read_region_labels(real_data / "mp3d" / "regions")
    instructions = []
    for name in ("R2R/R2R_train.json", "REVERIE/REVERIE_train.json"):
        for it in json.loads((real_data / name).read_text()):
            instructions += [(it["scan"], it["path"][-1], t) for t in it["instructions"]]
    assert infer_code_names(labels, instructions) == ROOM_CODES
    store = ObjectStore(real_data / "REVERIE" / "BBox")
    scans = sorted({s for s, _ in labels})[:30]
    top = code_objects({k: v for k, v in labels.items() if k[0] in scans}, {s: store.get(s).objects_at for s in scans})
    assert {"towel", "toilet", "sink"} & set(top[10]) and {"nightstand", "pillow"} & set(top[11])
    accuracy, held_out = fallback_accuracy([real_graphs.get(s) for s in real_graphs.scans()], labels)
    assert held_out > 2000 and accuracy > 0.75  # measured 0.81 (the most common code alone: 0.21)


@pytest.mark.realdata
def test_real_houses_see_objects_from_several_times_their_targets(real_data: Path, real_graphs) -> None:
    from soonav.features.provider import build_vocabularies, object_features
    from soonav.scenes.object_layer import ObjectLayerStore
    from soonav.scenes.objects import ObjectStore
    from soonav.scenes.sightings import SightingStore

    store = ObjectStore(real_data / "REVERIE" / "BBox")
    layers = ObjectLayerStore(store, real_graphs)  # triangulated once for the 90 houses, then cached
    sightings = SightingStore(layers, real_graphs)
    scans = (real_data / "mp3d" / "splits" / "scenes_val.txt").read_text().split()[:3]
    features = object_features(
        store, real_graphs, build_vocabularies(store, scans), regions=real_data / "mp3d" / "regions"
    )
    ratios, covered, total = [], 0, 0
    for scan in scans:
        index = store.get(scan)
        for obj_id, seen in sightings.get(scan).by_object.items():
            targets = set(index.viewpoints_of(obj_id)) & set(real_graphs.get(scan).index)
            if not targets:
                continue
            ratios.append(len(seen) / len(targets))
            covered, total = covered + len(targets & set(seen)), total + len(targets)
        obj_id, seen = max(sightings.get(scan).by_object.items(), key=lambda kv: len(kv[1]))
        far = max((s for vp, s in seen.items() if vp not in index.viewpoints_of(obj_id)), key=lambda s: s.distance)
        channel = features.vocab.categories.index(layers.get(scan).objects[obj_id].name)
        x = features(scan, far.viewpoint)
        assert all(x[v, channel] > 0 for v in far.views)  # seen from afar, in the features
    assert np.mean(ratios) >= 3.0  # measured 6.3 on the val houses at 8 m
    assert covered / total > 0.95, covered / total  # an object shows at (almost) every viewpoint annotating it
