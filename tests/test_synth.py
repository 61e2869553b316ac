"""The generated benchmark (fao-synth): determinism, formats, geometry, descriptions, protocol."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest

from soonav.datasets.fao import read_fao
from soonav.errors import DataError
from soonav.scenes.geometry import FOCAL
from soonav.scenes.mp3d import GraphStore
from soonav.scenes.objects import ObjectStore
from soonav.synth import SPLITS, ensure_benchmark, generate_benchmark, preset_config
from soonav.synth.benchmark import split_houses
from soonav.synth.episodes import choose_descriptions, make_item
from soonav.synth.furnish import Object3D
from soonav.synth.house import generate_house
from soonav.synth.project import project_boxes
from soonav.synth.relations import relations
from soonav.synth.resolve import Description, Mention, Relation, SceneFacts, resolve
from soonav.synth.stats import benchmark_stats
from soonav.synth.text import is_plural, region_names, render

TINY = preset_config("tiny")


@pytest.fixture(scope="module")
def bench(tmp_path_factory) -> Path:
    return generate_benchmark(tmp_path_factory.mktemp("synth") / "tiny", preset="tiny", seed=0, progress=False)


@pytest.fixture(scope="module")
def houses():
    return [generate_house(0, k, TINY) for k in range(TINY.houses)]


def _files(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


def test_same_seed_gives_byte_identical_files(bench, tmp_path):
    again = generate_benchmark(tmp_path / "again", preset="tiny", seed=0, progress=False)
    first, second = _files(bench), _files(again)
    assert len(first) > 100 and first.keys() == second.keys()
    assert all(first[k] == second[k] for k in first)
    other = generate_benchmark(tmp_path / "other", preset="tiny", seed=1, progress=False)
    assert _files(other)["connectivity/scans.txt"] != first["connectivity/scans.txt"]


def test_layout_ids_and_loaders(bench):
    graphs = GraphStore(bench / "connectivity").load_all()
    assert len(graphs) == TINY.houses
    scans = (bench / "connectivity" / "scans.txt").read_text().split()
    split_scans = [s for name in ("train", "val", "test") for s in (bench / f"scenes_{name}.txt").read_text().split()]
    assert sorted(split_scans) == sorted(scans)
    objects = ObjectStore(bench / "BBox")
    ids: list[int] = []
    for scan, graph in graphs.items():
        assert re.fullmatch(r"[A-Za-z0-9]{11}", scan)
        assert all(re.fullmatch(r"[0-9a-f]{32}", vp) for vp in graph.viewpoints)
        assert np.isfinite(graph.dist).all(), f"{scan}: graph not connected"
        levels = (graph.positions[:, 2] - 1.5) / 1.5  # two storeys 3 m apart, a landing half-way
        assert np.abs(levels - np.round(levels)).max() < 0.15 and set(np.round(levels)) == {0.0, 1.0, 2.0}
        assert len(objects.get(scan).by_object) > 10
    for split in SPLITS:
        for item in read_fao(bench / "FAO" / f"{split}.json"):
            ids.append(item.instr_id)
            graph, index = graphs[item.scan], objects.get(item.scan)
            assert len(item.paths) == TINY.starts and all(len(g) == 5 for g in item.instructions)
            obj_id = item.targets[0].obj_id
            assert item.targets == index.targets(obj_id)  # polygons exactly as the object files give them
            assert {p[-1] for p in item.paths} <= item.target_viewpoints
            for path in item.paths:
                goal_d = graph.dist[graph.idx(path[0]), [graph.idx(v) for v in item.target_viewpoints]].min()
                assert graph.path_length(list(path)) == pytest.approx(goal_d)
    assert all(isinstance(i, int) for i in ids) and len(set(ids)) == len(ids)


def test_val_seen_instrs_reuse_train_instructions_with_new_starts(bench):
    train = read_fao(bench / "FAO" / "train.json")
    by_text = {it.instructions: it for it in train}
    reused = read_fao(bench / "FAO" / "val_seen_instrs.json")
    assert reused
    for item in reused:
        old = by_text[item.instructions]
        assert old.scan == item.scan and old.target_viewpoints == item.target_viewpoints
        assert set(item.starts) != set(old.starts)
    seen_house = read_fao(bench / "FAO" / "val_seen_house.json")
    train_scans = set((bench / "scenes_train.txt").read_text().split())
    assert {it.scan for it in seen_house} <= train_scans
    assert not {it.targets[0].obj_id for it in seen_house if it.scan == train[0].scan} & {
        it.targets[0].obj_id for it in train if it.scan == train[0].scan
    }
    unseen = {it.scan for s in ("val_unseen_house", "test") for it in read_fao(bench / "FAO" / f"{s}.json")}
    assert unseen and not unseen & train_scans


def test_every_full_description_resolves_to_its_object(houses):
    n = 0
    for k, house in enumerate(houses):
        facts = SceneFacts(house)
        rng = np.random.default_rng(k)
        for desc in choose_descriptions(house, 50, rng):
            assert resolve(house, desc, facts) == [desc.obj_id]
            full = render(desc, rng)[4].lower()
            assert full.count(".") <= 3
            words = [desc.target.category, *[v for _, v in desc.target.attributes]]
            words += [r.other.category for r in desc.relations] + [t.category for t in desc.traits]
            for word in words:
                word = word.replace("#", " ")
                assert word in full or (word.endswith("f") and word[:-1] in full), (word, full)
            for kind in (desc.region, *desc.nearby):  # room types may be written as a room noun
                assert any(noun in full for noun in region_names(kind)), (kind, full)
            n += 1
    assert n >= 20


def test_resolver_rejects_and_counts():
    # category + room type only: every object of that category in a room of that type fits
    house = generate_house(0, 0, TINY)
    facts = SceneFacts(house)
    chairs = [o for o in house.objects if o.name == house.objects[0].name]
    loose = Description(
        "x", Mention(house.objects[0].name), (), house.plan.rooms[house.objects[0].room].kind, None, (), ()
    )
    got = resolve(house, loose, facts)
    assert house.objects[0].obj_id in got and len(got) == sum(
        1 for o in chairs if house.plan.rooms[o.room].kind == loose.region
    )
    wrong = Description("x", Mention(house.objects[0].name), (), "no such room", None, (), ())
    assert resolve(house, wrong, facts) == []


def test_name_alone_is_often_ambiguous(houses):
    targets = ambiguous = 0
    for k, house in enumerate(houses):
        names = [o.name for o in house.objects]
        for desc in choose_descriptions(house, 50, np.random.default_rng(k)):
            targets += 1
            ambiguous += names.count(desc.target.category) > 1
    assert ambiguous / targets > 0.4


def _box(center, half, facing=None) -> Object3D:
    return Object3D("0", "thing", 0, np.array(center, float), np.array(half, float), facing)


def test_relations_hand_cases():
    table = _box((0, 0, 0.4), (0.6, 0.4, 0.4), facing=(0.0, 1.0))  # front faces +y
    vase = _box((0.1, 0.0, 0.9), (0.1, 0.1, 0.1))
    lamp = _box((0, 0, 2.5), (0.2, 0.2, 0.1))
    right = _box((-1.0, 0.0, 0.4), (0.2, 0.2, 0.4))  # facing the table's front (from +y), -x is your right
    ahead = _box((0.0, 1.2, 0.3), (0.3, 0.3, 0.3))
    assert relations(vase, table) == {"on"} and relations(table, vase) == {"under"}
    assert relations(lamp, table) == {"above"} and relations(table, lamp) == {"below"}
    assert "right of" in relations(right, table) and "next to" in relations(right, table)
    assert "in front of" in relations(ahead, table)


def test_projection_hand_case():
    cam = np.array([0.0, 0.0, 1.5])
    corners = _box((0.0, 2.0, 1.5), (0.1, 0.1, 0.1)).corners()[None]
    ((views, boxes),) = project_boxes(cam, corners)
    assert 12 in views  # heading 0 at the horizon
    lo, hi = 320 - FOCAL * 0.1 / 1.9, 320 + FOCAL * 0.1 / 1.9
    assert boxes[views.index(12)] == (
        math.floor(lo),
        math.floor(240 - FOCAL * 0.1 / 1.9),
        math.ceil(hi) - math.floor(lo),
        math.ceil(240 + FOCAL * 0.1 / 1.9) - math.floor(240 - FOCAL * 0.1 / 1.9),
    )
    assert 12 + 6 not in views  # looking backwards


def _ray(graph, vp, center):
    h, e = center
    return graph.positions[graph.idx(vp)], np.array([math.sin(h) * math.cos(e), math.cos(h) * math.cos(e), math.sin(e)])


def test_rays_to_box_centres_meet_at_the_object(bench, houses):
    graphs, objects = GraphStore(bench / "connectivity"), ObjectStore(bench / "BBox")
    misses, errors = [], []
    for house in houses:
        graph, index = graphs.get(house.scan), objects.get(house.scan)
        for obj in house.objects:
            targets = index.targets(obj.obj_id)
            if len(targets) < 2:
                continue
            (p, u), (q, v) = (
                _ray(graph, targets[0].viewpoint, targets[0].center),
                _ray(graph, targets[-1].viewpoint, targets[-1].center),
            )
            w0, b = p - q, u @ v
            denom = 1 - b * b
            if denom < 0.05:  # nearly parallel rays do not locate anything
                continue
            s = (b * (v @ w0) - (u @ w0)) / denom
            t = ((v @ w0) - b * (u @ w0)) / denom
            a, c = p + s * u, q + t * v
            misses.append(np.linalg.norm(a - c))
            errors.append(np.linalg.norm((a + c) / 2 - obj.center))
    assert len(misses) > 30
    print(f"rays: median miss {np.median(misses):.3f} m, median error {np.median(errors):.3f} m over {len(misses)}")
    assert np.median(misses) < 0.1 and np.median(errors) < 0.3


def test_starts_follow_the_fao_protocol(houses):
    house = houses[0]
    rng = np.random.default_rng(3)
    for desc in choose_descriptions(house, 5, rng):
        planned = make_item(house, desc, rng, starts=10, groups=1, min_distance=18.0)
        targets = [house.graph.idx(v) for v in planned.item.target_viewpoints]
        allowed = {round(18.0 * 0.8**k, 6) for k in range(60)}
        assert len(set(planned.item.starts)) == 10
        for path, threshold in zip(planned.item.paths, planned.thresholds):
            assert round(threshold, 6) in allowed
            assert house.graph.dist[house.graph.idx(path[0]), targets].min() >= threshold


def test_split_houses_are_disjoint():
    config = preset_config("default")
    roles = split_houses(24, 0, config)
    all_ids = roles["train"] + roles["val"] + roles["test"]
    assert sorted(all_ids) == list(range(24 + config.extra_unseen_houses))
    assert len(roles["val"]) >= 1 and len(roles["test"]) >= 1


def test_ensure_benchmark_caches_and_refuses_foreign_folders(tmp_path, monkeypatch):
    monkeypatch.setenv("SOONAV_CACHE", str(tmp_path / "cache"))
    path = ensure_benchmark(preset="tiny", progress=False)
    assert path == tmp_path / "cache" / "fao-synth-tiny-0" and (path / "benchmark.json").exists()
    stamp = (path / "benchmark.json").stat().st_mtime_ns
    assert ensure_benchmark(preset="tiny", progress=False) == path
    assert (path / "benchmark.json").stat().st_mtime_ns == stamp
    foreign = tmp_path / "mine"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("keep me")
    with pytest.raises(DataError):
        generate_benchmark(foreign, preset="tiny", progress=False)
    assert (foreign / "notes.txt").read_text() == "keep me"


def test_cli_and_stats(tmp_path, capsys):
    from soonav.cli import main

    assert (
        main(["data", "synth", "--preset", "tiny", "--houses", "3", "--out", str(tmp_path / "b"), "--no-progress"]) == 0
    )
    assert "episodes" in capsys.readouterr().out
    stats = benchmark_stats(tmp_path / "b")
    assert stats["houses"] == 3 and stats["splits"]["train"]["episodes"] > 0
    assert 25 <= stats["words"]["full"] <= 50
    # annotation density near REVERIE's (MP3D_STATS.md: 2.7 objects per viewpoint, 2 target viewpoints per object)
    assert 1.5 <= stats["objects_per_viewpoint"]["mean"] <= 4.5
    assert 1 <= stats["target_viewpoints_median"] <= 3


# --- description quality: a scan for the defects templates are prone to --------------------------------

KNOWN_PLURALS = ("clothes", "towels", "books", "curtains", "shoes", "stairs")
_REPEAT = re.compile(r"\b(?:the|a|an) ([a-z-]+(?: [a-z-]+)?) (?:in|on|at|inside|of) (?:the|a|an) \1\b", re.I)

_ADJS = r"(?:(?!(?:with|that|has|in|on|of|and|the|to|near|by)\b)[\w-]+,? ){0,4}"  # up to 4 adjectives


def _defects(parts: tuple[str, ...], target: str) -> list[str]:
    """What is wrong with one five-part description of an object named ``target`` (raw name)."""
    target = target.replace("#", " ")
    out = []
    for name, text in zip(("attributes", "relations", "region", "nearby_region", "full"), parts):
        if not text.strip() or len(text.split()) < 2:
            out.append(f"{name}: empty")
            continue
        if not (text[0].isupper() and text.endswith(".")) or re.search(r"[#{}]|\s[,.]|\.\.|  ", text):
            out.append(f"{name}: malformed {text!r}")
        if m := _REPEAT.search(text):
            out.append(f"{name}: repeated {m.group(0)!r}")
        if m := re.search(r"\b(\w+) \1\b", text, re.I):
            out.append(f"{name}: doubled word {m.group(0)!r}")
        for word in KNOWN_PLURALS:
            bad = (
                rf"\b{word} (?:is|was|has|sits|stands)\b",
                rf"\b(?:a|an|another|one) {_ADJS}{word}\b",
                rf"\bthere is {_ADJS}{word}\b",
                rf"\b{word}(?:es|s)\b",
            )
            for pattern in bad:
                if m := re.search(pattern, text, re.I):
                    out.append(f"{name}: agreement {m.group(0)!r}")
        if is_plural(target) and name != "nearby_region":
            if m := re.search(rf"\b(?:it (?:is|stands|can)|{target} is)\b", text, re.I):
                out.append(f"{name}: singular verb for plural {target!r}: {m.group(0)!r}")
        if name == "region" and re.search(rf"\bin (?:the|a|an) (?:[\w-]+ )?{target}\b", text, re.I):
            out.append(f"region: the room is called like the target {text!r}")
    if len(re.findall(r"[.!?]", parts[4])) > 3:
        out.append(f"full: more than three sentences {parts[4]!r}")
    return out


@pytest.fixture(scope="module")
def default_bench(tmp_path_factory) -> Path:
    return generate_benchmark(tmp_path_factory.mktemp("synth") / "default", preset="default", seed=0, progress=False)


def test_generated_descriptions_have_no_known_defects(bench, default_bench):
    n, problems, rooms = 0, [], set()
    for root in (bench, default_bench):
        for split in SPLITS:
            for item in read_fao(root / "FAO" / f"{split}.json"):
                for group in item.instructions:
                    n += 1
                    problems += [f"{item.scan}/{item.instr_id}: {p}" for p in _defects(group, item.targets[0].obj_name)]
                    rooms.update(
                        re.findall(r"\b(powder room|toilet room|half bathroom|stairwell|staircase)\b", group[4])
                    )
    assert n > 250
    assert not problems, "\n".join(problems[:20])
    assert {"stairwell", "staircase"} & rooms  # the scan covered the rooms that need a room noun
    assert {"powder room", "toilet room", "half bathroom"} & rooms


def test_defect_scan_catches_the_known_defects():
    ok = ("Small, grey.", "It is on the bed.", "The bed is in the bedroom.", "The bedroom is near a hallway.", "X y.")
    assert _defects(ok, "bed") == []
    assert _defects(("a", *ok[1:]), "bed") == ["attributes: empty"]
    assert any("repeated" in p for p in _defects((*ok[:4], "Find the toilet in the toilet."), "toilet"))
    assert any("agreement" in p for p in _defects(("The clothes is grey.", *ok[1:]), "clothes"))
    assert any("agreement" in p for p in _defects((*ok[:4], "Find a folded, grey clothes."), "clothes"))
    assert _defects((*ok[:4], "Find a tall shelf in the office with three books."), "shelf") == []
    assert any("singular verb" in p for p in _defects(("It is grey.", *ok[1:]), "clothes"))
    assert any("called like" in p for p in _defects((ok[0], ok[1], "It is in the toilet.", *ok[3:]), "toilet"))
    assert any("three" in p for p in _defects((*ok[:4], "A b. C d. E f. G h."), "bed"))


def _hand_description(target: str) -> Description:
    """A target in a toilet room next to another toilet room and the stairs, with plural mentions everywhere."""
    shelf, towels = Mention("shelf", (("color", "white"),)), Mention("towels")
    return Description(
        obj_id="0",
        target=Mention(target, (("size", "small"), ("color", "grey"))),
        relations=(
            Relation("on", shelf),
            Relation("next to", towels),
            Relation("left of", shelf),
            Relation("below", towels),
        ),
        region="toilet",
        floor=1,
        traits=(Mention("towels", (), 2), Mention("clothes", (("color", "red"),))),
        nearby=("toilet", "stairs"),
    )


@pytest.mark.parametrize("target", ["clothes", "books", "toilet", "bed"])
def test_plural_names_and_room_nouns_render_cleanly(target):
    desc = _hand_description(target)
    seen = set()
    for seed in range(60):
        parts = render(desc, np.random.default_rng(seed))
        assert _defects(parts, target) == [], parts
        assert target != "toilet" or "toilet room" not in " ".join(parts)  # no "the toilet in the toilet room"
        rooms = set(re.findall(r"(?:the|a|another) (powder room|toilet room|half bathroom)", " ".join(parts)))
        assert len(rooms) == 1, parts  # one noun for the room type throughout a render
        seen.update(parts)
    text = " ".join(seen)
    if is_plural(target):
        assert re.search(rf"\b(?:They are|{target} are)\b", text) and f"a {target}" not in text
        assert re.search(rf"\bthere are (?:[\w-]+,? )*{target}\b", text)
    else:
        assert re.search(rf"\b(?:It is|{target} is)\b", text) and re.search(
            rf"\bthere is an? (?:[\w-]+,? )*{target}", text
        )
    assert "another white shelf" in text and "other towels" in text and "another towels" not in text
    assert "two sets of towels" in text and "red clothes" in text and "a red clothes" not in text
    assert re.search(r"another (?:powder room|half bathroom|toilet room)", text)
    assert "the stairwell" in text or "the staircase" in text


def test_plural_detection():
    assert all(is_plural(w) for w in ("clothes", "towels", "books", "kitchen#towels", "stairs"))
    assert not any(is_plural(w) for w in ("glass", "bus", "canvas", "bed", "coffee#table", "tv", "iris"))


def test_a_door_fits_a_wall_of_the_least_length_whatever_its_rounding():
    """Two rooms sharing the wall x = 2 over y in [1.7, 3.0], exactly DOOR_WIDTH + 0.4 m, whose margins cross by an
    ulp in floating point: the door goes in the wall's middle (generating 384 houses with seed 1 stopped here)."""
    from soonav.synth.layout import DOOR_WIDTH, Room, _doors

    rooms = [Room(0, 0, 0.0, 1.7, 2.0, 3.0, "hallway"), Room(1, 0, 2.0, 1.7, 4.0, 3.0, "bedroom")]
    (door,) = _doors(rooms, np.random.default_rng(0))
    assert (door.axis, door.at) == ("x", 2.0)
    assert door.lo >= 1.7 + 0.2 - 1e-9 and door.hi <= 3.0 - 0.2 + 1e-9
    assert door.hi - door.lo == pytest.approx(DOOR_WIDTH)
