"""The weight average (``train.weight_average``): the warmed-up moving average, evaluated, saved and resumed."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch
from test_training_fixtures import write_tiny_benchmark

from soonav.config import ConfigError, RunConfig, apply_overrides
from soonav.training.checkpoint import load_checkpoint
from soonav.training.trainer import Trainer
from soonav.training.weight_average import WeightAverage

FAST = ["train.batch_size=4", "train.progress=false", "train.tensorboard=false", "train.lr=1e-2",
        "agent.hidden=32", "env.max_steps=10", "train.eval_batch_size=16", "train.weight_average=0.9"]  # fmt: skip


def test_the_average_follows_the_warmed_up_rule_and_applied_restores_the_weights() -> None:
    torch.manual_seed(0)
    net = torch.nn.Sequential(torch.nn.Linear(3, 2), torch.nn.BatchNorm1d(2))
    average = WeightAverage(net, 0.9)
    want = {k: v.clone() for k, v in net.state_dict().items() if v.is_floating_point()}
    assert "1.num_batches_tracked" not in average.values  # an integer counter is not averaged
    for n in range(30):
        with torch.no_grad():
            for p in net.parameters():
                p.add_(torch.randn_like(p))
        decay = min(0.9, (1 + n) / (10 + n))
        for k, v in net.state_dict().items():
            if k in want:
                want[k] = decay * want[k] + (1 - decay) * v
        average.update(net)
    assert average.updates == 30
    assert all(torch.allclose(average.values[k], want[k], atol=1e-6) for k in want)
    own = {k: v.clone() for k, v in net.state_dict().items()}
    with average.applied(net):
        assert torch.equal(net[0].weight, average.values["0.weight"])
        assert not torch.equal(net[0].weight, own["0.weight"])
    assert all(torch.equal(v, own[k]) for k, v in net.state_dict().items())
    with pytest.raises(ValueError, match="decay must lie in"):
        WeightAverage(net, 1.0)


class WatchedTrainer(Trainer):
    """A trainer that notes the weights each validation scored, by iteration."""

    def validate(self, splits=None, final=False):
        if not final:
            self.validated = getattr(self, "validated", {})
            self.validated[self.step] = {k: v.detach().clone() for k, v in self.agent.state_dict().items()}
        return super().validate(splits, final)


def _config(bench: Path, out: Path, *extra: str) -> RunConfig:
    return apply_overrides(RunConfig(agent_name="gbe", data=str(bench), out=str(out)), [*FAST, *extra])


def test_a_run_evaluates_saves_and_resumes_the_average(tmp_path: Path) -> None:
    """Every checkpoint's model is the average (what the run validated), the training weights ride beside it, and
    a run cut at iteration 3 and resumed ends where the uninterrupted one does in both."""
    bench = write_tiny_benchmark(tmp_path / "tiny")
    common = ["train.eval_every=3", "train.checkpoint_every=3", "train.keep_every=3", "agent.dropout=0.1"]
    whole = WatchedTrainer(_config(bench, tmp_path / "whole", "train.iterations=6", *common))
    whole.fit()
    kept = load_checkpoint(tmp_path / "whole" / "checkpoints" / "iter_3.pt")
    trained = kept["extra"]["training_weights"]
    assert kept["extra"]["average_updates"] == 3
    assert any(not torch.equal(kept["model"][k], trained[k]) for k in trained)  # the average is not the step's
    seen = whole.validated[3]  # the validation at iteration 3 scored the saved model
    assert all(torch.equal(seen[k], kept["model"][k]) for k in kept["model"])
    first = Trainer(_config(bench, tmp_path / "split", "train.iterations=3", *common))
    first.fit()
    resumed = Trainer(_config(bench, tmp_path / "split", "train.iterations=6", *common), resume=True)
    assert resumed.average.updates == 3
    resumed.fit()
    a, b = (load_checkpoint(t.run_dir / "checkpoints" / "last.pt") for t in (whole, resumed))
    assert all(torch.equal(a["model"][k], b["model"][k]) for k in a["model"])
    assert all(torch.equal(a["extra"]["training_weights"][k], b["extra"]["training_weights"][k]) for k in trained)


def test_a_decay_outside_zero_to_one_is_refused_naming_the_option() -> None:
    for bad in ("1", "-0.1"):
        with pytest.raises(ConfigError, match="train.weight_average must be >= 0 and < 1"):
            apply_overrides(RunConfig(), [f"train.weight_average={bad}"])
