"""``agent.a2c_stop=false``: A2C's policy term over the moves only (STOP learns from imitation and recognition)."""

from __future__ import annotations

import numpy as np
import torch
from test_training_fixtures import tiny_gbe

from soonav.agents.losses import a2c_loss, move_log_probs
from soonav.config import RunConfig, apply_overrides


def test_move_log_probs_leave_stop_out_of_the_softmax() -> None:
    torch.manual_seed(0)
    logits = [torch.randn(4, 5, requires_grad=True) for _ in range(2)]
    choices = [np.array([0, 2, 4, 1]), np.array([3, 0, 0, 1])]
    log_probs, moved = move_log_probs(logits, choices)
    assert moved.tolist() == [[False, True, True, True], [True, False, False, True]]
    for z, c, lp in zip(logits, choices, log_probs):
        want = torch.log_softmax(z.detach()[:, 1:], 1)
        for b in np.flatnonzero(c > 0):
            assert torch.isclose(lp[b], want[b, c[b] - 1])
    grads = torch.autograd.grad(sum((lp * torch.from_numpy(m)).sum() for lp, m in zip(log_probs, moved)), logits)
    assert all(float(g[:, 0].abs().max()) == 0.0 for g in grads)  # nothing reaches STOP's logit
    assert all(float(g[:, 1:].abs().max()) > 0.0 for g in grads)


def test_a2c_policy_masks_drop_the_policy_term_only() -> None:
    torch.manual_seed(0)
    t, b = 3, 4
    log_probs = [torch.randn(b, requires_grad=True) for _ in range(t)]
    entropies = [torch.rand(b) for _ in range(t)]
    values = [torch.randn(b, requires_grad=True) for _ in range(t)]
    rewards = np.random.default_rng(0).normal(size=(t, b))
    masks = np.ones((t, b), dtype=bool)
    masks[2, 3] = False
    keep = np.ones((t, b), dtype=bool)
    keep[1, 0] = keep[0, 2] = False
    args = (entropies, values, rewards, masks, np.zeros(b), 0.9)
    _, all_logs = a2c_loss(log_probs, *args)
    _, kept_logs = a2c_loss(log_probs, *args, policy_masks=keep)
    assert kept_logs["a2c_value"] == all_logs["a2c_value"] and kept_logs["entropy"] == all_logs["entropy"]
    loss, _ = a2c_loss(log_probs, *args, policy_masks=keep)
    grads = torch.autograd.grad(loss, log_probs)
    assert float(grads[1][0]) == 0.0 and float(grads[0][2]) == 0.0 and float(grads[2][3]) == 0.0
    assert float(grads[0][0]) != 0.0


def test_gbes_a2c_without_stop_sends_no_policy_gradient_to_stop(tmp_path) -> None:
    """On one sampled GBE rollout (A2C alone: entropy, stop and localisation terms off), the loss's gradient at the
    STOP logits is zero with ``a2c_stop=false`` and not with the default; the critic's term is the same."""
    env, episodes, config, agent = tiny_gbe(tmp_path, max_steps=8)
    config.entropy, config.stop_weight, config.loc_weight = 0.0, 0.0, 0.0
    agent.train()
    torch.manual_seed(2)
    rollout = agent._rollout(env, episodes, "sample", "nearest_frontier")  # step by step: grads at each step's logits
    assert any((c == 0).any() for c in rollout.choices) and any((c > 0).any() for c in rollout.choices)
    stop_grads, logs = {}, {}
    for a2c_stop in (True, False):
        config.a2c_stop = a2c_stop
        loss, logs[a2c_stop] = agent.losses(rl=rollout)
        grads = torch.autograd.grad(loss, rollout.logits, retain_graph=True, allow_unused=True)
        stop_grads[a2c_stop] = max(float(g[:, 0].abs().max()) for g in grads if g is not None)
    assert stop_grads[False] == 0.0 < stop_grads[True]
    assert logs[False]["a2c_value"] == logs[True]["a2c_value"]
    assert logs[False]["a2c_policy"] != logs[True]["a2c_policy"]


def test_a2c_stop_is_an_agent_option() -> None:
    assert apply_overrides(RunConfig(), ["agent.a2c_stop=false"]).agent.a2c_stop is False
    assert RunConfig().agent.a2c_stop is True


def test_the_replayed_rollout_gives_the_step_by_step_moves_only_loss(tmp_path) -> None:
    env, episodes, config, agent = tiny_gbe(tmp_path, max_steps=8)
    config.a2c_stop = False
    agent.eval()  # no dropout: both paths draw the same actions
    logs = []
    for rollout in (agent.rollout, agent._rollout):
        torch.manual_seed(2)
        rec = rollout(env, episodes, "sample", "nearest_frontier")
        logs.append(agent.losses(rl=rec)[1])
    assert logs[0].keys() == logs[1].keys()
    for key in ("a2c_policy", "a2c_value", "entropy", "loss_rl"):
        assert abs(logs[0][key] - logs[1][key]) < 1e-5, key
