"""GBE's gradient taken one rollout's graph at a time (``Agent.backward``) equals the whole loss's."""

from __future__ import annotations

from dataclasses import replace

import pytest
import torch
from test_training_fixtures import tiny_gbe

from soonav.agents import make_agent


def gradients(agent: torch.nn.Module) -> dict[str, torch.Tensor]:
    out = {n: p.grad.clone() for n, p in agent.named_parameters() if p.grad is not None}
    agent.zero_grad(set_to_none=True)
    return out


@pytest.mark.parametrize("form,feature_dropout", [("balanced", 0.0), ("natural", 0.0), ("decision", 0.0),
                                                  ("balanced", 0.3)])  # fmt: skip
@pytest.mark.parametrize("name", ["gbe", "gbe_no_ge", "gbe_paper"])
def test_backward_in_parts_equals_the_whole_losss_gradient(
    tmp_path, name: str, form: str, feature_dropout: float
) -> None:
    """The same gradient and logs; with feature dropout (each rollout's own channel mask, drawn at its reset) the
    teacher-forced replay, run after the sampled rollout's reset, still reads its own instruction state and mask."""
    env, episodes, config, base = tiny_gbe(tmp_path, max_steps=8)
    config = replace(config, stop_recognition=form, stop_weight=1.0, feature_dropout=feature_dropout)
    torch.manual_seed(0)
    agent = make_agent(name, config, base.vocab, base.feature_dim, base.angle_dim)
    agent.train()
    torch.manual_seed(1)
    loss, whole_logs = agent.rollout_loss(env, episodes)
    loss.backward()
    whole = gradients(agent)
    torch.manual_seed(1)
    parts_logs = agent.backward(env, episodes)
    parts = gradients(agent)
    assert set(parts) == set(whole) and whole
    for key, grad in whole.items():
        assert torch.allclose(parts[key], grad, atol=1e-6, rtol=1e-4), key
    assert set(parts_logs) == set(whole_logs)
    for key, value in whole_logs.items():
        assert parts_logs[key] == pytest.approx(value, rel=1e-5, abs=1e-6), key
    assert whole_logs["loss_stop"] > 0 and whole_logs["loss_loc"] > 0  # both pooled terms were in play


@pytest.mark.parametrize("mode,teacher", [("teacher", "reference"), ("sample", "nearest_frontier")])
def test_loss_pool_counts_the_steps_the_stop_loss_reads(tmp_path, mode: str, teacher: str) -> None:
    """The counts recorded while tracing (no outputs yet) are those of the replayed outputs: the decision form's
    steps with a move besides STOP (from the logits), every form's active steps on and off a target."""
    import numpy as np

    from soonav.agents.base import LossPool
    from soonav.agents.losses import stop_against_moves

    env, episodes, _, agent = tiny_gbe(tmp_path, max_steps=8)
    torch.manual_seed(1)
    rec = agent.rollout(env, episodes, mode, teacher)
    has_move = [stop_against_moves(z)[1] for z in rec.logits]
    on = [m & (d == 0.0) for d, m in zip(rec.distances, rec.masks)]
    off = [m & (d != 0.0) for d, m in zip(rec.distances, rec.masks)]
    assert LossPool.of([rec], "balanced") == LossPool(int(np.sum(on)), int(np.sum(off)), int(rec.loc_loss is not None))
    decision = LossPool.of([rec], "decision")
    assert (decision.at_target, decision.elsewhere) == (
        sum(int((a & h).sum()) for a, h in zip(on, has_move)),
        sum(int((a & h).sum()) for a, h in zip(off, has_move)),
    )
    from soonav.agents.base import Rollout

    made = Rollout(
        distances=[np.array([0.0, 3.0, 0.0]), np.array([2.0, 0.0, 1.0])],
        masks=[np.array([True, True, False]), np.array([True, True, True])],
        movable=[np.array([False, True, True]), np.array([True, True, False])],
        located=2,
    )
    assert LossPool.of([made, made], "balanced") == LossPool(4, 6, 2)
    assert LossPool.of([made], "natural") == LossPool(2, 3, 1)
    assert LossPool.of([made], "decision") == LossPool(1, 2, 1)  # a step without a move weighs nothing


def test_the_trainer_takes_the_agents_gradient_and_a_reference_agents_loss(tmp_path, monkeypatch) -> None:
    """One process: ``train_step`` asks our agent for its gradient (``Agent.backward``); an agent of another package
    (the frozen 6a83043 GBE ``benchmarks/train.py`` times, no ``backward``) trains by its loss's backward."""
    import sys
    from pathlib import Path

    from test_training_fixtures import write_tiny_benchmark

    from soonav.agents import channel_words
    from soonav.agents.gbe import GBE
    from soonav.config import RunConfig, apply_overrides
    from soonav.training.trainer import Trainer, make_optimizer

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
    import reference

    bench = write_tiny_benchmark(tmp_path / "tiny")
    fast = ["train.batch_size=4", "train.progress=false", "train.tensorboard=false", "agent.hidden=32",
            "env.max_steps=8"]  # fmt: skip
    trainer = Trainer(apply_overrides(RunConfig(agent_name="gbe", data=str(bench), out=str(tmp_path / "r")), fast))
    calls = []
    monkeypatch.setattr(GBE, "backward", lambda self, env, eps: calls.append(len(eps)) or {"loss": 0.0})
    trainer.train_step()
    assert calls == [4]
    ref = reference.AGENTS["gbe"](
        trainer.config.agent, trainer.vocab, trainer.features.dim, trainer.env.config.angle_dim,
        channel_words(trainer.features),
    )  # fmt: skip
    trainer.agent = trainer.model = ref
    trainer.optimizer = make_optimizer(list(ref.parameters()), trainer.config)
    before = [p.detach().clone() for p in ref.parameters()]
    logs = trainer.train_step()
    assert logs["loss"] > 0 and any(not torch.equal(a, p) for a, p in zip(before, ref.parameters()))
