"""``soonav.training.memory``: freed memory stays with the process (fewer page faults), and the trainer sets it."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from test_training_fixtures import write_tiny_benchmark

from soonav.training import memory

#: A process that allocates and frees a 32 MB tensor 30 times (as a training step's replay does) and prints its
#: minor page faults over the loop; with ``hold`` it first calls ``hold_freed_memory``.
LOOP = """
import json, resource, sys, torch
from soonav.training import memory
held = memory.hold_freed_memory() if sys.argv[1] == "hold" else None
x = torch.ones(256, 32768)
before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
for _ in range(30):
    y = x * 2.0
    del y
print(json.dumps({"held": held, "faults": resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before}))
"""


def faults(mode: str) -> dict:
    out = subprocess.run([sys.executable, "-c", LOOP, mode], capture_output=True, text=True, check=True).stdout
    return json.loads(out.strip().splitlines()[-1])


@pytest.mark.skipif(not sys.platform.startswith("linux") or memory._mallopt() is None, reason="needs glibc's malloc")
def test_held_memory_is_reused_instead_of_faulted_in_again() -> None:
    default, held = faults("default"), faults("hold")
    assert held["held"] is True
    # 30 x 32 MB re-mapped is about 245,000 faults of 4 kB pages; kept, the heap grows over the first few rounds
    # (3 to 7 blocks faulted in, 24,600-57,400 faults, as the heap settles) and is re-used after that
    assert default["faults"] > 100_000, default
    assert held["faults"] < default["faults"] / 3, (held, default)


def test_the_trainer_holds_freed_memory_unless_told_not_to(tmp_path: Path, monkeypatch) -> None:
    bench_dir = write_tiny_benchmark(tmp_path / "tiny")
    from soonav.config import RunConfig, apply_overrides
    from soonav.training.trainer import Trainer

    calls: list[bool] = []
    monkeypatch.setattr(memory, "hold_freed_memory", lambda: calls.append(True) or True)
    for value, expected in (("true", [True]), ("false", [])):
        calls.clear()
        cfg = apply_overrides(
            RunConfig(agent_name="random", data=str(bench_dir), out=str(tmp_path / value)),
            [f"train.hold_freed_memory={value}", "train.progress=false", "train.tensorboard=false"],
        )
        Trainer(cfg).lock.release()
        assert calls == expected, value


def test_predict_holds_freed_memory_as_its_run_did(tmp_path: Path, monkeypatch) -> None:
    import dataclasses

    from soonav.training import predict as predicting
    from soonav.training.run import Run

    bench_dir = write_tiny_benchmark(tmp_path / "tiny")
    calls: list[bool] = []
    monkeypatch.setattr(memory, "hold_freed_memory", lambda: calls.append(True) or True)
    for value, expected in ((True, [True]), (False, [])):
        calls.clear()
        run = Run.untrained_random()
        run.config.train = dataclasses.replace(run.config.train, hold_freed_memory=value)
        monkeypatch.setattr(predicting, "open_run", lambda *_, run=run: run)
        out = tmp_path / f"sub-{value}.json"
        predicting.predict("random", bench_dir / "FAO" / "val_unseen_house.json", out)
        assert calls == expected and out.exists(), value
