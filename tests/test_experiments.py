"""The demo pipeline end to end on the tiny preset, and the recipe tables."""

import json
from pathlib import Path

import pytest

from soonav.cli import main
from soonav.config import split_evaluation_only
from soonav.experiments.recipes import RECIPES, TABLE3, get_recipe
from soonav.experiments.report import cell, format_text_table, paper_rows

DEMO = TABLE3.paper_rows_only()  # what soonav demo trains


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("SOONAV_CACHE", str(tmp_path / "cache"))
    return tmp_path


def test_tiny_demo_prints_table3_and_writes_the_report(cache, capsys):
    out = cache / "demo"
    assert main(["demo", "--budget", "tiny", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "Expected: about" in text.splitlines()[0]  # says how long up front
    table = text[text.index("Table 3") :]
    for label in ("Random", "Explorer", "Speaker-Follower", "RCM", "AuxRN", "GBE w/o GE", "GBE"):
        assert any(line.startswith(label + " ") for line in table.splitlines()), label
    assert "Graph transformer" not in table  # rows beyond the paper: soonav demo --beyond-paper
    for split in ("Val seen instruction", "Val seen house", "Unseen house (test)"):
        assert split in table
    report = json.loads((out / "report.json").read_text())
    assert [r["label"] for r in report["rows"]] == [v.label for v in DEMO.variants]
    assert report["splits"][-2:] == ["val_unseen_house", "test"]  # selection split and test side by side
    for row in report["rows"]:
        for split in report["splits"]:
            for metric in ("OSR", "SR", "SPL", "SFPL"):
                cell_stat = row["splits"][split][metric]
                v, (lo, hi) = cell_stat["mean"], cell_stat["ci95"]
                assert 0.0 <= lo <= v <= hi <= 1.0 and {"mean", "std", "ci95", "ci95_houses"} <= set(cell_stat)
                assert cell_stat["ci95_houses"][0] <= cell_stat["ci95_houses"][1] and cell_stat["houses"] >= 1
    pairs = {(f["split"], f["better"], f["worse"], f["metric"]) for f in report["findings"]}
    assert ("test", "GBE", "AuxRN", "SR") in pairs and ("val_unseen_house", "GBE", "GBE w/o GE", "SPL") in pairs
    for f in report["findings"]:
        lo, hi = f["ci95"]
        assert lo <= f["difference"] <= hi and f["separated"] == (lo > 0 or hi < 0)
        lo, hi = f["ci95_houses"]
        assert lo <= hi and f["separated_houses"] == (lo > 0 or hi < 0)
    md = (out / "report.md").read_text()
    assert "Houses first" in md and "houses and objects | separated |" in md
    assert "Published (SOON paper" in md and "different data" in md
    assert "## Where the agents stop" in md and "## The paper's findings" in md and "## 95% intervals" in md
    stopping = {r["label"]: r["splits"] for r in report["stopping"]}
    assert set(stopping) == {v.label for v in DEMO.variants}
    for cells in stopping.values():
        for c in cells.values():
            assert 0.0 <= c["stopped_on_target"] <= c["reached"] <= 1.0 and c["episodes"] > 0
    figures = [p for p in report["figures"]]
    assert any("curve_SR" in f for f in figures) and any("episode_0" in f for f in figures)
    assert any("figure5.png" in f for f in figures)
    # every run wrote an EvalAI submission per split that validates strictly
    bench = report["data"]
    gbe_run = next(r["run_dir"] for r in report["runs"] if r["label"] == "GBE")
    sub = Path(gbe_run) / "predictions" / "test.json"
    assert json.loads((Path(gbe_run) / "config.json").read_text())["train"]["select_metric"] == "SPL"
    assert main(["eval", "--strict", "--annotations", f"{bench}/FAO/test.json", "--submission", str(sub)]) == 0
    # a second run re-uses the finished runs instead of training again
    assert main(["demo", "--budget", "tiny", "--out", str(out)]) == 0
    assert capsys.readouterr().out.count("re-used the finished run") == len(DEMO.variants)
    n = len(DEMO.variants)  # the wall time is this command's: it says the re-used runs' training is not in it
    assert f"(this command; {n} of {n} runs re-used, their training not counted)." in (out / "report.md").read_text()
    assert "re-used" not in md.split("Wall time")[1].split("\n")[0]  # the first command trained every run
    own = [r["run_seconds"] for r in report["runs"]]  # each run's own time, also when it is re-used
    assert all(s > 0 for s in own) and "Training time of the runs: " in md
    again = json.loads((out / "report.json").read_text())["runs"]
    assert [r["run_seconds"] for r in again] == own and all(r["reused"] for r in again)
    # another recipe sharing the runs folder re-uses the identical GBE run (both modalities on)
    args = ["benchmark", "modalities", "--budget", "tiny", "--runs", str(out / "runs"), "--out", str(cache / "mod")]
    assert main(args) == 0
    text = capsys.readouterr().out
    assert text.count("re-used the finished run") == 1 and "vision on, language on" in text


def test_the_demo_leaves_the_rows_beyond_the_paper_out():
    beyond = [v.label for v in TABLE3.variants if v.beyond_paper]
    assert beyond == ["Graph transformer (beyond the paper)"]
    assert [v.label for v in DEMO.variants] == [v.label for v in TABLE3.variants if not v.beyond_paper]
    assert ("GBE", "Explorer (name only, hand-written floor)") in DEMO.findings
    assert all(beyond[0] not in pair for pair in DEMO.findings) and any(beyond[0] in p for p in TABLE3.findings)


def test_recipes_cover_the_papers_tables():
    assert set(RECIPES) == {
        "table3", "modalities", "granularity", "r2r", "gbe-ablation", "speaker-follower", "ge-teacher",
        "graph-transformer-ablation", "stop-calibration",
    }  # fmt: skip
    calibration = get_recipe("stop-calibration")  # its offset rows train nothing: the plain rows' models scored again
    plain = {v.agent for v in calibration.variants if not v.overrides}
    offsets = [v for v in calibration.variants if v.overrides]
    assert plain == {"gbe", "graph_transformer"} and {v.agent for v in offsets} == plain
    assert all(split_evaluation_only(v.overrides) == ((), v.overrides) for v in offsets)
    ge = get_recipe("ge-teacher")  # GBE's two GE teachers and none: the rows other recipes share, plus one
    assert [v.agent for v in ge.variants] == ["gbe_no_ge", "gbe", "gbe"] and ge.variants[1].overrides == ()
    assert ge.variants[2].overrides == ("agent.ge_teacher=shortest_route",)
    for recipe in (
        "table3",
        "r2r",
        "speaker-follower",
    ):  # Speaker-Follower rows are the method: with its speaker's items
        row = next(v for v in get_recipe(recipe).variants if v.label == "Speaker-Follower")
        assert row.augment is not None
    assert [v.overrides for v in get_recipe("granularity").variants][0] == ("agent.granularity=name",)
    assert len({v.overrides for v in get_recipe("modalities").variants}) == 4
    with pytest.raises(Exception, match="unknown recipe"):
        get_recipe("table9")


def test_cells_and_tables():
    assert cell({"mean": 0.1234, "std": 0.01}, "SR", True) == "12.3±1.0"
    assert cell({"mean": 5.2, "std": 0.0}, "NE", False) == "5.2"
    rows = paper_rows(DEMO, list(DEMO.splits))
    assert rows[-1][:5] == ["GBE", "98.6", "98.4", "97.9", "44.2"]
    text = format_text_table(rows, TABLE3, list(TABLE3.splits))
    assert "Unseen house (test)" in text.splitlines()[0] and text.splitlines()[1].split()[:4] == [
        "agent",
        "OSR",
        "SR",
        "SPL",
    ]


def test_benchmark_paper_rows_trains_what_the_demo_trains(monkeypatch):
    from soonav.experiments import command

    class Resolved(Exception):
        pass

    def resolve(recipe, *args, **kwargs):  # the recipe the benchmark goes on with, before any data is touched
        raise Resolved([v.label for v in recipe.variants])

    monkeypatch.setattr(command, "resolve_data", resolve)
    for args, rows in ((["--paper-rows"], DEMO.variants), ([], TABLE3.variants)):
        with pytest.raises(Resolved) as got:
            main(["benchmark", "table3", "--budget", "tiny", *args])
        assert got.value.args[0] == [v.label for v in rows]


def test_benchmark_rows_trains_the_rows_named_and_keeps_their_findings(monkeypatch, capsys):
    from soonav.experiments import command

    class Resolved(Exception):
        pass

    def resolve(recipe, *args, **kwargs):
        raise Resolved(recipe)

    monkeypatch.setattr(command, "resolve_data", resolve)
    with pytest.raises(Resolved) as got:  # named in any order: kept in the recipe's
        main(["benchmark", "graph-transformer-ablation", "--row", "Graph transformer", "--row", "GBE"])
    recipe = got.value.args[0]
    assert [v.label for v in recipe.variants] == ["GBE", "Graph transformer"]
    assert recipe.findings == (("Graph transformer", "GBE"),)
    three = get_recipe("graph-transformer-ablation").only_rows(["Graph transformer", "w/o global branch", "GBE"])
    assert three.findings == (("Graph transformer", "GBE"), ("Graph transformer", "w/o global branch"))
    assert main(["benchmark", "graph-transformer-ablation", "--row", "GBE", "--row", "RCM"]) == 2
    err = capsys.readouterr().err
    assert "no row 'RCM'" in err and "its rows: GBE, Graph transformer" in err


def test_a_report_says_how_long_its_runs_trained_overrides_included(tmp_path):
    """The report's budget line reads the runs' own configs: a recipe run with ``train.iterations`` and
    ``train.batch_size`` overrides says what its runs trained, not the budget's figures."""
    from soonav.config import RunConfig, apply_overrides, to_dict
    from soonav.experiments.recipes import BUDGETS, Variant
    from soonav.experiments.report import trained_length
    from soonav.experiments.runner import RunResult

    def run(name: str, *overrides: str, scored_only: bool = False, agent: str = "gbe") -> RunResult:
        folder = tmp_path / name
        folder.mkdir()
        config = apply_overrides(RunConfig(), [*BUDGETS["short"].overrides(), *overrides])
        (folder / "config.json").write_text(json.dumps(to_dict(config)))
        return RunResult(Variant(name, agent), 0, folder, {}, scored_only=scored_only)

    short = BUDGETS["short"]
    plain = run("plain")
    assert trained_length([plain], short) == "Budget `short`: 300 iterations of batch 48 per run"
    floor = run("floor", "train.iterations=0", agent="explorer")  # a hand-written agent trains nothing
    assert trained_length([plain, floor], short) == trained_length([plain], short)
    longer = run("longer", "train.iterations=375", "train.batch_size=64", "train.lr_schedule=cosine")
    assert trained_length([longer], short) == (
        "Budget `short` changed by the recipe's overrides: 375 iterations of batch 64, cosine learning rate per run"
    )
    assert "300 iterations of batch 48; 375 iterations" in trained_length([plain, longer], short)
    scored = run("scored", "train.iterations=7", scored_only=True)  # another row's model: not a run of its own
    assert trained_length([plain, scored], short) == trained_length([plain], short)


def test_the_speaker_stage_trains_its_own_iterations(tmp_path):
    from soonav.experiments.recipes import BUDGETS, Variant
    from soonav.experiments.runner import run_config

    short = BUDGETS["short"]
    follower = run_config(Variant("SF", "speaker_follower"), 0, tmp_path, tmp_path, short, [])
    speaker = run_config(Variant("speaker", "speaker"), 0, tmp_path, tmp_path, short, [])
    assert follower.train.iterations == 300 and speaker.train.iterations == short.speaker_iterations == 900
    assert follower.train.batch_size == 48 and speaker.train.batch_size == short.speaker_batch_size == 16
    tiny = BUDGETS["tiny"]  # no speaker budget of its own: the row's
    assert run_config(Variant("speaker", "speaker"), 0, tmp_path, tmp_path, tiny, []).train.iterations == 4


def test_overrides_may_follow_options(cache, capsys):
    # the override reaches the run config (and a bad value is a one-line error naming the key)
    args = ["benchmark", "table3", "--budget", "tiny", "--out", str(cache / "o"), "agent.hidden=abc"]
    assert main(args) == 2
    assert "agent.hidden" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["data", "check", "stray"])


def test_checkpoints_are_selected_on_the_unseen_validation_split_never_test(tmp_path):
    from types import SimpleNamespace

    from soonav.errors import DataError
    from soonav.training.trainer import selection_split

    def bench(*splits):
        return SimpleNamespace(eval_splits=list(splits), root=tmp_path)

    assert selection_split(bench("val_seen_instrs", "val_seen_house", "val_unseen_house", "test")) == "val_unseen_house"
    assert selection_split(bench("val_seen", "val_unseen")) == "val_unseen"
    with pytest.raises(DataError, match="no split to select"):
        selection_split(bench("val_seen_house", "test"))


def test_regenerated_houses_get_new_run_folders_not_the_old_runs(tmp_path) -> None:
    from soonav.experiments.recipes import BUDGETS, Variant
    from soonav.experiments.runner import run_config
    from soonav.io import write_json

    def out(bench: Path) -> str:
        return run_config(Variant("GBE", "gbe"), 0, bench, tmp_path / "runs", BUDGETS["tiny"], ()).out

    bench = tmp_path / "bench"
    bench.mkdir()
    plain = out(bench)  # no manifest: the config alone names the run
    write_json(bench / "benchmark.json", {"builder": "fao-synth", "builder_version": "3", "preset": "x", "seed": 0})
    v3 = out(bench)
    assert v3 != plain and out(bench) == v3  # stable for the same data
    write_json(bench / "benchmark.json", {"builder": "fao-synth", "builder_version": "4", "preset": "x", "seed": 0})
    assert out(bench) not in (v3, plain)


def test_runs_finished_before_a_config_field_was_added_are_reused_only_when_identical(tmp_path) -> None:
    from soonav.config import to_dict
    from soonav.experiments.recipes import BUDGETS, Variant
    from soonav.experiments.runner import _finished_before, run_config, run_digest
    from soonav.io import write_json

    bench, runs = tmp_path / "bench", tmp_path / "runs"
    bench.mkdir()
    write_json(bench / "benchmark.json", {"builder": "fao-synth", "builder_version": "6", "preset": "x", "seed": 0})
    config = run_config(Variant("GBE", "gbe"), 0, bench, runs, BUDGETS["tiny"], ())

    def old_run(edit=None, rename=None) -> Path:
        saved = to_dict(config)
        del saved["agent"]["explore_budget"]  # trained before the field existed
        if edit:
            edit(saved)
        name = rename or f"gbe-{run_digest(saved, bench)}-seed0"
        write_json(runs / name / "config.json", {**saved, "out": str(runs / name)})
        write_json(runs / name / "metrics.json", {"final": {"splits": {}}})
        (runs / name / "DONE").write_text("4\n")
        return runs / name

    first = old_run()
    assert first.name != Path(config.out).name  # today's digest covers the added field
    assert _finished_before(runs, config, 0)[0] == first
    assert _finished_before(runs, config, 1) is None  # another seed
    write_json(bench / "benchmark.json", {"builder": "fao-synth", "builder_version": "7", "preset": "x", "seed": 0})
    assert _finished_before(runs, config, 0) is None  # trained on the houses of another generator version
    write_json(bench / "benchmark.json", {"builder": "fao-synth", "builder_version": "6", "preset": "x", "seed": 0})
    first.rename(tmp_path / "away")
    old_run(edit=lambda c: c["agent"].update(hidden=64))  # another model
    old_run(rename="gbe-00000000-seed0")  # a config that is not the one its name says
    assert _finished_before(runs, config, 0) is None


def test_workers_end_when_the_benchmark_process_is_killed(tmp_path) -> None:
    import os
    import signal
    import subprocess
    import sys
    import time

    pidfile = tmp_path / "worker.pid"
    script = f"""
import multiprocessing, os, time
from concurrent.futures import ProcessPoolExecutor
from soonav.experiments.runner import exit_with_parent
pool = ProcessPoolExecutor(1, multiprocessing.get_context("spawn"), initializer=exit_with_parent,
                           initargs=(os.getpid(), 0.2))
pool.submit(time.sleep, 120)
time.sleep(1.0)
open({str(pidfile)!r}, "w").write(str(next(iter(pool._processes))))
time.sleep(120)
"""
    parent = subprocess.Popen([sys.executable, "-c", script])
    try:
        deadline = time.time() + 60
        while not pidfile.exists() or not pidfile.read_text():
            assert time.time() < deadline and parent.poll() is None, "the worker never started"
            time.sleep(0.1)
        worker = int(pidfile.read_text())
        os.kill(parent.pid, signal.SIGKILL)  # no clean-up code runs in the parent
        parent.wait()
        deadline = time.time() + 20
        while time.time() < deadline:
            try:
                os.kill(worker, 0)
            except ProcessLookupError:
                return  # the worker ended by itself
            if open(f"/proc/{worker}/stat").read().split()[2] == "Z":
                return  # ended, waiting to be reaped
            time.sleep(0.2)
        os.kill(worker, signal.SIGKILL)
        raise AssertionError("the worker outlived its parent")
    finally:
        if parent.poll() is None:
            parent.kill()


def test_the_longest_runs_train_first_and_ties_keep_their_order() -> None:
    from soonav.experiments.runner import training_order

    agents = [v.agent for v in TABLE3.variants] * 2  # random, explorer, SF, RCM, AuxRN, GBE w/o GE, GBE, GT; twice
    order = [agents[i] for i in training_order(agents)]
    assert order[:6] == ["graph_transformer", "graph_transformer", "gbe_no_ge", "gbe", "gbe_no_ge", "gbe"]
    assert order[6:10] == ["rcm", "rcm", "auxrn", "auxrn"] and order[-2:] == ["random", "random"]
    assert training_order(["speaker_follower", "rcm"]) == [1, 0] and training_order(["gbe", "gbe_no_ge"]) == [0, 1]


def test_a_suites_eta_weighs_its_tasks_by_their_expected_time(tmp_path) -> None:
    import numpy as np
    import torch

    from soonav.experiments.recipes import BUDGETS, Variant
    from soonav.experiments.runner import Task, run_config, task_cost
    from soonav.training.checkpoint import save_checkpoint

    long = BUDGETS["long"]

    def task(agent: str) -> Task:
        return Task(agent, agent, config=run_config(Variant(agent, agent), 0, tmp_path, tmp_path, long, []))

    speaker, augment = task("speaker"), Task("items", "items", augment=("s", "b", 4000, 0))
    followers = [task(a) for a in ("speaker_follower", "rcm", "auxrn", "gbe_no_ge", "gbe")]
    assert speaker.config is not None and speaker.config.train.iterations == long.speaker_iterations
    assert task_cost(augment) < task_cost(speaker) < task_cost(followers[0]) < task_cost(followers[-1])
    assert task_cost(task("random")) < task_cost(augment)  # no training: its final evaluation only
    # table3 at `long` on one worker, seed 0: once its speaker stage is done, the ETA is that stage's time
    # times the rest over it, about 48x (a count of tasks would say 6x)
    suite = [speaker, augment, *followers]
    rest = sum(task_cost(t) for t in suite[1:]) / task_cost(speaker)
    assert 45 < rest < 50 and task_cost(followers[-1]) == pytest.approx(1.52 * long.iterations / 400)
    # a run the suite resumes costs the iterations its last checkpoint has not trained
    gbe = followers[-1].config
    assert gbe is not None
    last = Path(gbe.out) / "checkpoints" / "last.pt"
    last.parent.mkdir(parents=True)
    save_checkpoint(last, torch.nn.Linear(1, 1), None, 2000, np.random.default_rng())
    assert task_cost(followers[-1]) == pytest.approx(1.52 * 1000 / 400)


def test_a_few_runs_on_several_workers_train_in_the_order_that_ends_first() -> None:
    from soonav.experiments.runner import TRAINING_COST, schedule_end, training_order

    agents = ["random", "explorer", "speaker_follower", "rcm", "auxrn", "gbe_no_ge", "gbe"]  # the demo's runs
    cost = [TRAINING_COST[a] for a in agents]
    longest = training_order(agents, workers=1)
    best = training_order(agents, workers=2)
    assert sorted(best) == list(range(len(agents)))
    ends = schedule_end([cost[i] for i in longest], 2), schedule_end([cost[i] for i in best], 2)
    assert ends[1] < ends[0] - 0.2  # GBE and GBE w/o GE on one worker, the three followers on the other
    assert ends[1] == pytest.approx(cost[2] + cost[3] + cost[4])  # the followers' worker ends last
    assert schedule_end([2.0, 1.0, 1.0], 2) == 2.0 and schedule_end([1.0, 1.0, 2.0], 2) == 3.0


def test_data_seeds_train_on_several_generated_benchmarks_and_pool_them(cache, capsys):
    out = cache / "ds"
    args = ["benchmark", "granularity", "--budget", "tiny", "--data-seeds", "2", "--jobs", "1", "--out", str(out),
            "agent.hidden=16", "env.max_steps=6"]  # fmt: skip
    assert main(args) == 0
    report = json.loads((out / "report.json").read_text())
    assert report["data_seeds"] == 2 and sorted({r["data_seed"] for r in report["runs"]}) == [0, 1]
    assert len(report["runs"]) == 2 * 4 and all(r["seeds"] == 2 for r in report["rows"])
    assert len({Path(r["run_dir"]).name for r in report["runs"]}) == 8  # each data seed has its own runs
    assert main(["benchmark", "granularity", "--data", "fao-reverie", "--data-seeds", "2", "--out", str(out)]) == 2
    assert "needs generated data" in capsys.readouterr().err


def test_a_report_of_the_finished_runs_trains_nothing_and_names_what_is_missing(cache, capsys):
    out, runs = cache / "suite", cache / "suite" / "runs"
    args = ["benchmark", "granularity", "--budget", "tiny", "--seeds", "2", "--jobs", "1", "--runs", str(runs),
            "agent.hidden=16", "env.max_steps=6"]  # fmt: skip
    assert main([*args, "--finished-only", "--out", str(out / "none")]) == 2  # nothing finished yet
    said = capsys.readouterr()
    assert "no finished run" in said.err and not list(runs.glob("*/DONE"))
    assert said.out.count("): not finished (not started: ") == 8
    assert main([*args, "--out", str(out / "full")]) == 0
    full = json.loads((out / "full" / "report.json").read_text())
    assert full["missing"] == [] and full["seconds"] > 0
    assert full["findings"] and all(  # two seeds a row: each finding's interval over the seeds and the objects
        f["ci95_runs"][0] <= f["ci95_runs"][1]
        and f["separated_runs"] == (f["ci95_runs"][0] > 0 or f["ci95_runs"][1] < 0)
        for f in full["findings"]
    )
    assert "seeds and objects" in (out / "full" / "report.md").read_text()
    cut = next(r for r in full["runs"] if r["label"] == full["rows"][1]["label"] and r["seed"] == 1)
    (Path(cut["run_dir"]) / "DONE").unlink()  # a suite stopped part way: this run is unfinished
    capsys.readouterr()
    assert main([*args, "--finished-only", "--out", str(out / "partial")]) == 0
    text = capsys.readouterr().out
    assert f"{cut['label']} (seed 1): not finished (at iteration 4 of 4: " in text  # its last.pt: it would resume
    assert text.count("re-used the finished run") == 7
    assert not (Path(cut["run_dir"]) / "DONE").exists()  # not trained again
    part = json.loads((out / "partial" / "report.json").read_text())
    assert part["missing"] == [f"{cut['label']} (seed 1)"] and part["seconds"] is None
    assert [r["seeds"] for r in part["rows"]] == [2, 1, 2, 2] and len(part["runs"]) == 7
    kept = next(r for r in full["rows"] if r["label"] == cut["label"])["splits"]["test"]["SR"]["values"]
    assert part["rows"][1]["splits"]["test"]["SR"]["values"] == kept[:1]  # the finished seed's own scores
    md = (out / "partial" / "report.md").read_text()
    assert "**Partial: 7 of 8 runs finished**" in md and f"Not finished: {cut['label']} (seed 1)." in md
    assert "Wall time: none" in md


@pytest.mark.parametrize("jobs", [1, 2])
def test_speaker_follower_rows_train_their_speaker_and_its_items_first(cache, capsys, jobs):
    from soonav.datasets.fao import read_fao

    out = cache / f"sf{jobs}"
    args = ["benchmark", "speaker-follower", "--budget", "tiny", "--jobs", str(jobs), "--out", str(out),
            "agent.hidden=16", "env.max_steps=6"]  # fmt: skip
    assert main(args) == 0
    text = capsys.readouterr().out
    assert "finished Speaker for Speaker-Follower (seed 0)" in text and "augmented items for Speaker-Follower" in text
    lines = text.splitlines()
    at = {
        key: next(i for i, line in enumerate(lines) if key in line)
        for key in ("finished Speaker for", "finished 80 augmented", "finished Speaker-Follower (seed 0)")
    }
    assert at["finished Speaker for"] < at["finished 80 augmented"] < at["finished Speaker-Follower (seed 0)"]
    report = json.loads((out / "report.json").read_text())
    runs = {r["label"]: Path(r["run_dir"]) for r in report["runs"]}
    augment = {k: json.loads((d / "config.json").read_text())["agent"]["augment"] for k, d in runs.items()}
    assert augment["Follower (no augmentation)"] == ""
    items = read_fao(augment["Speaker-Follower"])
    assert len(items) == 80 and all(it.instr_id.startswith("aug-") for it in items)  # 10 per tiny train item
    told = Path(augment["Speaker-Follower"]).with_suffix(".log").read_text()  # the speaker's grounding, kept
    assert "speaker on val_unseen_house: NLL per word" in told and "wrote 80 speaker-described items" in told
    speaker = Path(augment["Speaker-Follower"]).parent
    assert speaker.name.startswith("speaker-") and (speaker / "DONE").exists()
    speaker_config = json.loads((speaker / "config.json").read_text())["train"]
    assert speaker_config["seed"] == 0 and speaker_config["iterations"] == 4  # trained at the row's budget
    assert speaker_config["final_eval_max_episodes"] == 400  # its final evaluation only logs the NLL
    logged = [json.loads(line) for line in (speaker / "train.log").read_text().splitlines()]
    assert max(r["iteration"] for r in logged) == 4 and any("val_nll_word" in r for r in logged)
    # again: every row is re-used and nothing of the speaker stage runs twice
    assert main(args) == 0
    text = capsys.readouterr().out
    assert text.count("re-used the finished run") == 2 and "finished" not in text.replace("the finished run", "")


def test_a_later_option_at_its_neutral_value_keeps_every_run_name(tmp_path) -> None:
    """Options added after runs were named (``agent.feature_dropout``, ``train.lr_schedule``, ...) must not
    rename finished runs: a saved config without the key and the same config with it at its neutral value
    have one digest; another value, another digest."""
    from soonav.config import RunConfig, to_dict
    from soonav.experiments.runner import NEUTRAL_ADDITIONS, run_digest

    config = to_dict(RunConfig(agent_name="gbe", data=str(tmp_path)))
    others = {("agent", "feature_dropout"): 0.3, ("train", "lr_schedule"): "cosine", ("train", "lr_warmup"): 100,
              ("train", "keep_every"): 250, ("agent", "return_to_best_stop"): False,
              ("env", "label_targets"): "success", ("agent", "target_name"): True,
              ("agent", "greedy_travel_cost"): 0.5, ("agent", "greedy_stop_offset"): -1.0,
              ("agent", "greedy_stop_threshold"): 0.5, ("env", "train_max_steps"): 20,
              ("agent", "stop_recognition"): "natural", ("train", "weight_average"): 0.99,
              ("agent", "a2c_stop"): False, ("agent", "sampled_stop_on_label"): True,
              ("env", "route_unvisited_targets"): True, ("agent", "node_positions"): True,
              ("agent", "input_dropout"): 0.4}  # fmt: skip
    assert set(others) == set(NEUTRAL_ADDITIONS)
    for (section, key), neutral in NEUTRAL_ADDITIONS.items():
        older = {**config, section: {k: v for k, v in config[section].items() if k != key}}
        assert config[section][key] == neutral
        assert run_digest(config, tmp_path) == run_digest(older, tmp_path), key
        changed = {**config, section: {**config[section], key: others[section, key]}}
        assert run_digest(changed, tmp_path) != run_digest(config, tmp_path), key


@pytest.mark.parametrize("key, other_value", [("checkpoint_minutes", 2.5), ("hold_freed_memory", False)])
def test_how_often_a_run_saves_itself_is_not_part_of_its_name_or_identity(tmp_path, key, other_value) -> None:
    """``train.checkpoint_minutes`` changes when ``last.pt`` is written and ``train.hold_freed_memory`` how the
    process holds memory, not what a run trains: any value (or none, as in runs saved before the key existed) gives
    one digest, and a finished run is re-used whatever its value."""
    from soonav.config import RunConfig, to_dict
    from soonav.experiments.runner import _finished, run_digest

    config = to_dict(RunConfig(agent_name="gbe", data=str(tmp_path)))
    older = {**config, "train": {k: v for k, v in config["train"].items() if k != key}}
    other = {**config, "train": {**config["train"], key: other_value}}
    assert run_digest(config, tmp_path) == run_digest(older, tmp_path) == run_digest(other, tmp_path)
    assert run_digest({**config, "train": {**config["train"], "lr": 5e-4}}, tmp_path) != run_digest(config, tmp_path)
    run = tmp_path / "run"
    run.mkdir()
    (run / "DONE").write_text("1\n")
    (run / "metrics.json").write_text('{"final": {}}')
    (run / "config.json").write_text(json.dumps(other))
    assert _finished(run, RunConfig(agent_name="gbe", data=str(tmp_path))) == {"final": {}}
    (run / "config.json").write_text(json.dumps({**other, "train": {**other["train"], "lr": 5e-4}}))
    assert _finished(run, RunConfig(agent_name="gbe", data=str(tmp_path))) is None


def test_a_finished_run_saved_before_a_neutral_field_existed_is_reused_in_its_own_folder(tmp_path) -> None:
    """A run that finished before a field of ``NEUTRAL_ADDITIONS`` was added keeps its name, and its config.json
    lacks the field: the benchmark re-uses it (read with today's fields at their defaults) instead of training
    it again in its own folder. A saved config that lacks a field whose absence changes the run is not re-used."""
    from soonav.config import RunConfig, to_dict
    from soonav.experiments.runner import NEUTRAL_ADDITIONS, _finished

    wanted = RunConfig(agent_name="graph_transformer", data=str(tmp_path))
    config = to_dict(wanted)
    run = tmp_path / "run"
    run.mkdir()
    (run / "DONE").write_text("1\n")
    (run / "metrics.json").write_text('{"final": {}}')
    for section, key in NEUTRAL_ADDITIONS:
        older = {**config, section: {k: v for k, v in config[section].items() if k != key}}
        (run / "config.json").write_text(json.dumps(older))
        assert _finished(run, wanted) == {"final": {}}, key
    older = {**config, "agent": {k: v for k, v in config["agent"].items() if k != "explore_budget"}}
    (run / "config.json").write_text(json.dumps(older))  # not neutral: the run trained without today's budget
    assert _finished(run, wanted) is None
    (run / "config.json").write_text(json.dumps({**config, "agent": {**config["agent"], "hidden": 64}}))
    assert _finished(run, wanted) is None


def test_the_full_budget_decays_its_learning_rate_and_short_trains_as_before() -> None:
    """``full`` trains with the cosine schedule chosen on val_unseen_house; ``short`` keeps the constant rate
    (its overrides, so its finished runs' names, are what they were)."""
    from soonav.config import RunConfig, apply_overrides
    from soonav.experiments.recipes import BUDGETS

    assert "train.lr_schedule=cosine" in BUDGETS["full"].overrides()
    assert not any(o.startswith("train.lr_schedule") for o in BUDGETS["short"].overrides())
    config = apply_overrides(RunConfig(agent_name="gbe"), list(BUDGETS["full"].overrides()))
    assert config.train.lr_schedule == "cosine" and config.train.iterations == 1625
    assert config.train.iterations * config.train.batch_size >= 103_000  # one epoch of fao-reverie's train split
    assert config.train.eval_max_episodes == 1000 and config.train.final_eval_max_episodes == 0  # the final on all
