"""``soonav data mix``: a benchmark whose train split adds other benchmarks' train houses, its other splits, houses,
object layers, rooms and vocabulary the primary's, so its validation episodes look as they do on the primary."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from soonav.cli import main
from soonav.data import Benchmark
from soonav.data.mix import build_mix
from soonav.errors import DataError
from soonav.synth import generate_benchmark


@pytest.fixture(scope="module")
def parts(tmp_path_factory) -> tuple[Path, Path]:
    root = tmp_path_factory.mktemp("parts")
    primary = generate_benchmark(root / "primary", preset="tiny", seed=0, progress=False)
    extra = generate_benchmark(root / "extra", preset="tiny", seed=7, progress=False)
    return primary, extra


@pytest.fixture(scope="module")
def mixed(parts, tmp_path_factory) -> Path:
    primary, extra = parts
    return build_mix(Benchmark.open(primary), [Benchmark.open(extra)], tmp_path_factory.mktemp("mix") / "mixed")


def test_the_mix_keeps_the_primarys_splits_and_adds_the_extras_train_houses(parts, mixed):
    primary, extra = (Benchmark.open(p) for p in parts)
    mix = Benchmark.open(mixed)
    assert set(mix.split_files) == set(primary.split_files)
    for split, file in primary.split_files.items():
        if split != "train":
            assert mix.split_files[split].read_bytes() == file.read_bytes(), split
            assert not mix.split_files[split].samefile(file)  # a copy: editing the mix's file leaves the primary's
    train = mix.items("train")
    assert len(train) == len(primary.items("train")) + len(extra.items("train"))
    assert [it.instr_id for it in train[: len(primary.items("train"))]] == [
        it.instr_id for it in primary.items("train")
    ]
    added = train[len(primary.items("train")) :]
    assert {it.scan for it in added} == set(extra.scans("train"))
    assert all(str(it.instr_id).startswith("mix1-") for it in added)
    assert [it.paths for it in added] == [it.paths for it in extra.items("train")]
    held_out = set(extra.scans("val_unseen_house")) | set(extra.scans("test"))
    assert held_out and not held_out & set(mix.graphs.scans())  # the extra's held-out houses stay out
    assert mix.scans("train") == sorted(set(primary.scans("train")) | set(extra.scans("train")))
    manifest = json.loads((mixed / "benchmark.json").read_text())
    assert manifest["builder"] == "mix" and manifest["vocabulary_scans"] == primary.scans("train")
    assert manifest["extras"][0]["episodes"] == len(extra.episodes("train"))


def test_the_primarys_views_are_what_the_primary_shows_and_the_extras_houses_are_seen(parts, mixed):
    primary, extra = (Benchmark.open(p) for p in parts)
    mix = Benchmark.open(mixed)
    ours, theirs = mix.features(), primary.features()
    assert ours.vocab.categories.names == theirs.vocab.categories.names  # the primary's vocabulary, not the union's
    assert ours.dim == theirs.dim
    for item in primary.items("val_unseen_house")[:3]:
        for vp in {vp for path in item.paths for vp in path}:
            np.testing.assert_array_equal(ours(item.scan, vp), theirs(item.scan, vp))
    item = extra.items("train")[0]
    views = np.stack([ours(item.scan, vp) for vp in mix.graphs.get(item.scan).viewpoints])
    assert views.any()  # the extra house's objects and rooms reach its views
    assert mix.object_layers.get(item.scan).objects == extra.object_layers.get(item.scan).objects
    env = mix.env()
    obs = env.reset(mix.episodes("train")[-2:])
    assert list(obs.viewpoint) == [ep.path[0] for ep in mix.episodes("train")[-2:]]


def test_a_house_in_two_parts_is_refused_naming_it(parts, tmp_path):
    primary, _ = parts
    bench = Benchmark.open(primary)
    with pytest.raises(DataError, match=f"house '{bench.scans('train')[0]}' is in two benchmarks"):
        build_mix(bench, [Benchmark.open(primary)], tmp_path / "twice")
    assert not (tmp_path / "twice").exists()


def test_a_folder_that_is_not_a_mix_is_never_replaced(parts, tmp_path):
    primary, extra = parts
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("keep")
    with pytest.raises(DataError, match="not a mixed benchmark"):
        build_mix(Benchmark.open(primary), [Benchmark.open(extra)], mine)
    assert (mine / "notes.txt").read_text() == "keep"


def test_data_mix_command_writes_a_benchmark_train_reads(parts, tmp_path, capsys):
    primary, extra = parts
    out = tmp_path / "cli-mix"
    assert main(["data", "mix", str(primary), "--extra", str(extra), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "train episodes:" in printed and str(out) in printed
    assert main(["data", "mix", str(primary), "--extra", str(extra), "--out", str(out)]) == 0  # a mix is rebuilt
    assert len(Benchmark.open(out).items("train")) == len(Benchmark.open(primary).items("train")) + len(
        Benchmark.open(extra).items("train")
    )


def test_real_houses_keep_their_views_beside_generated_ones(real_data, parts, tmp_path):
    """fao-reverie mixed with generated houses: its validation views equal fao-reverie's own."""
    primary = Benchmark.open("fao-reverie", data_root=real_data)
    _, extra = parts
    mix = Benchmark.open(build_mix(primary, [Benchmark.open(extra)], tmp_path / "reverie-mix"))
    ours, theirs = mix.features(), primary.features()
    assert ours.vocab.categories.names == theirs.vocab.categories.names
    for item in primary.items("val_unseen_house")[:: len(primary.items("val_unseen_house")) // 4][:4]:
        for vp in item.paths[0]:
            np.testing.assert_array_equal(ours(item.scan, vp), theirs(item.scan, vp))
    scan = Benchmark.open(extra).scans("train")[0]
    assert np.stack([ours(scan, vp) for vp in mix.graphs.get(scan).viewpoints]).any()
