"""Two CPU ranks (gloo) train a few iterations with DDP and end with identical parameters."""

from __future__ import annotations

import os
import signal
import socket
import time
from pathlib import Path

import pytest
import torch
import torch.multiprocessing as mp
from test_training_fixtures import write_tiny_benchmark

from soonav.agents.language import available

WORLD = 2


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _environment(rank: int, port: int) -> None:
    os.environ.update(
        {
            "RANK": str(rank),
            "LOCAL_RANK": str(rank),
            "WORLD_SIZE": str(WORLD),
            "MASTER_ADDR": "127.0.0.1",
            "MASTER_PORT": str(port),
        }
    )


def _rank(rank: int, port: int, bench: str, out: str, agent: str) -> None:
    _environment(rank, port)
    from soonav.config import RunConfig, apply_overrides
    from soonav.training import distributed
    from soonav.training.trainer import Trainer

    cfg = apply_overrides(
        RunConfig(agent_name=agent, data=bench, out=out),
        [
            "train.iterations=3",
            "train.batch_size=3",
            "train.eval_every=2",
            "train.progress=false",
            "train.tensorboard=false",
            "agent.hidden=32",
            "env.max_steps=8",
            "train.lr=1e-2",
        ],  # fmt: skip
    )
    trainer = Trainer(cfg)
    assert trainer.dist.world == WORLD and trainer.dist.rank == rank
    trainer.fit()
    torch.save(trainer.agent.state_dict(), Path(out) / f"params_rank{rank}.pt")
    distributed.shutdown(trainer.dist)


@pytest.mark.parametrize(
    "agent",
    ["gbe", pytest.param("graph_transformer", marks=pytest.mark.skipif(not available(), reason="needs MiniLM"))],
)
def test_two_ranks_end_with_identical_parameters(agent: str, tmp_path: Path) -> None:
    bench = write_tiny_benchmark(tmp_path / "bench")
    out = tmp_path / "run"
    out.mkdir()
    mp.spawn(_rank, args=(_free_port(), str(bench), str(out), agent), nprocs=WORLD, join=True)
    a = torch.load(out / "params_rank0.pt", weights_only=True)
    b = torch.load(out / "params_rank1.pt", weights_only=True)
    assert a.keys() == b.keys()
    assert all(torch.equal(a[k], b[k]) for k in a)
    initial = torch.load(out / "checkpoints" / "last.pt", weights_only=True)
    assert initial["step"] == 3
    assert (out / "metrics.json").exists() and (out / "predictions" / "val_unseen_house.json").exists()


def _signalled_rank(rank: int, port: int, bench: str, out: str) -> None:
    """Rank 1 alone gets a SIGTERM during iteration 2 of 6; each rank records where it stopped and how."""
    _environment(rank, port)
    from soonav.config import RunConfig, apply_overrides
    from soonav.training import distributed
    from soonav.training.interrupt import StopRequested
    from soonav.training.trainer import Trainer

    items = ["train.iterations=6", "train.batch_size=3", "train.eval_every=0", "train.checkpoint_every=100",
             "train.checkpoint_minutes=0", "train.progress=false", "train.tensorboard=false", "agent.hidden=32",
             "env.max_steps=8"]  # fmt: skip
    trainer = Trainer(apply_overrides(RunConfig(agent_name="gbe", data=bench, out=out), items))
    step = trainer.train_step

    def signalled() -> dict:
        logs = step()
        if rank == 1 and trainer.step == 2:
            os.kill(os.getpid(), signal.SIGTERM)  # handled after this iteration, on this rank only
        return logs

    trainer.train_step = signalled
    try:
        trainer.fit()
        code = 0
    except StopRequested as stop:
        code = int(stop.code)
    (Path(out) / f"stopped_rank{rank}").write_text(f"{trainer.step} {code}")
    distributed.shutdown(trainer.dist)


def test_a_signal_to_one_rank_stops_every_rank_at_that_iteration_with_its_checkpoint(tmp_path: Path) -> None:
    bench = write_tiny_benchmark(tmp_path / "bench")
    out = tmp_path / "run"
    out.mkdir()
    ranks = mp.spawn(_signalled_rank, args=(_free_port(), str(bench), str(out)), nprocs=WORLD, join=False)
    deadline = time.monotonic() + 180
    while not ranks.join(timeout=5):
        if time.monotonic() > deadline:  # a rank left waiting in a collective: fail, do not hang the suite
            for process in ranks.processes:
                process.kill()
            pytest.fail("the ranks did not stop together: one was left waiting on the other")
    told = [(out / f"stopped_rank{r}").read_text().split() for r in range(WORLD)]
    assert told == [["2", str(128 + signal.SIGTERM)]] * WORLD  # both left after iteration 2, neither waits on the other
    assert torch.load(out / "checkpoints" / "last.pt", weights_only=True)["step"] == 2  # rank 0 kept it
    assert not (out / "DONE").exists()
