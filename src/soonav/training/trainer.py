"""One training loop for every agent: batched rollouts, validation with the official metrics,
best and last checkpoints (exact resume), TensorBoard scalars, and a run directory.

Run directory: ``config.json``, ``vocab.json``, ``features.json`` (object-feature vocabulary),
``train.log``, ``metrics.json``, ``checkpoints/{last,best}.pt``, ``predictions/<split>.json``
(EvalAI submission format) and ``tb/`` (TensorBoard).
"""

from __future__ import annotations

import json
import math
import os
import time
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from soonav.agents import Agent, channel_words, make_agent
from soonav.agents.text import Vocab, build_vocab
from soonav.config import RunConfig, to_dict
from soonav.datasets.episode import Episode, FaoItem
from soonav.env import SoonEnv
from soonav.evaluation.metrics import aggregate, soon_score
from soonav.evaluation.submission import write_submission
from soonav.evaluation.trajectory import Trajectory
from soonav.io import write_json, write_text
from soonav.training import distributed
from soonav.training.checkpoint import load_checkpoint, restore_rng, save_checkpoint
from soonav.training.data import Benchmark, benchmark_features, load_benchmark


class EpisodeSampler:
    """Seeded epochs of shuffled episodes; the same global batches on every rank, then sharded."""

    def __init__(self, count: int, generator: np.random.Generator):
        self.count, self.generator = count, generator
        self.order = generator.permutation(count)
        self.position = 0

    def next(self, size: int) -> np.ndarray:
        """Indices of the next ``size`` episodes (a new permutation when an epoch ends)."""
        out = []
        while len(out) < size:
            if self.position >= self.count:
                self.order, self.position = self.generator.permutation(self.count), 0
            take = min(size - len(out), self.count - self.position)
            out.extend(self.order[self.position : self.position + take].tolist())
            self.position += take
        return np.asarray(out, dtype=np.int64)

    def state(self) -> dict:
        """What a checkpoint keeps."""
        return {"order": torch.from_numpy(self.order.copy()), "position": int(self.position)}

    def load(self, state: dict) -> None:
        """Put back :meth:`state`."""
        self.order, self.position = state["order"].numpy().astype(np.int64), int(state["position"])


def make_optimizer(params: list[torch.nn.Parameter], config: RunConfig) -> torch.optim.Optimizer | None:
    """RMSProp (the paper's) or Adam / AdamW / SGD; None for an agent without parameters."""
    if not params:
        return None
    t = config.train
    kinds = {
        "rmsprop": torch.optim.RMSprop,
        "adam": torch.optim.Adam,
        "adamw": torch.optim.AdamW,
        "sgd": torch.optim.SGD,
    }
    if t.optimizer not in kinds:
        from soonav.config import ConfigError

        raise ConfigError(f"train.optimizer must be one of {', '.join(kinds)}, not '{t.optimizer}'")
    return kinds[t.optimizer](params, lr=t.lr, weight_decay=t.weight_decay)


def score_trajectories(bench_graphs: object, items: list[FaoItem], trajectories: list[Trajectory]) -> dict[str, float]:
    """Official SOON metrics over these trajectories (every one scored; an evaluation subset is allowed)."""
    by_id = {it.instr_id: it for it in items}
    scores = [soon_score(bench_graphs.get(by_id[t.item_id].scan), by_id[t.item_id], t) for t in trajectories]
    return aggregate(scores)


def run_agent(
    agent: Agent, env: SoonEnv, episodes: list[Episode], batch_size: int, desc: str | None = None
) -> list[Trajectory]:
    """Greedy trajectories for episodes, in batches (progress bar when ``desc``)."""
    agent.eval()
    out: list[Trajectory] = []
    batches = range(0, len(episodes), batch_size)
    bar = tqdm(batches, desc=desc, unit="batch", leave=False, disable=desc is None)
    for start in bar:
        out.extend(agent.run(env, episodes[start : start + batch_size]))
    agent.train()
    return out


class Trainer:
    """Builds everything a run needs from a :class:`RunConfig` and trains (``fit``)."""

    def __init__(self, config: RunConfig, bench: Benchmark | None = None, resume: bool = False):
        self.config = config
        t = config.train
        self.dist = distributed.init_distributed(t.device)
        if t.threads > 0:
            torch.set_num_threads(t.threads)
        torch.manual_seed(t.seed)
        self.generator = np.random.default_rng(t.seed)
        self.bench = bench or load_benchmark(config.data, config.data_root or None)
        self.run_dir = Path(config.out or f"runs/{config.agent_name}-{Path(str(config.data)).name}-seed{t.seed}")
        self.features = benchmark_features(self.bench, config.features)
        self.train_episodes = self.bench.episodes("train")
        self.vocab = build_vocab(self.train_episodes)
        self.env = SoonEnv(self.bench.graphs, self.features, config.env)
        self.agent = make_agent(
            config.agent_name,
            config.agent,
            self.vocab,
            self.features.dim,
            self.env.config.angle_dim,
            channel_words(self.features),
        )
        self.agent.to(self.dist.device)
        self.model = distributed.wrap(self.agent, self.dist)
        self.optimizer = make_optimizer([p for p in self.agent.parameters() if p.requires_grad], config)
        self.sampler = EpisodeSampler(len(self.train_episodes), self.generator)
        self.step = 0
        self.best = -math.inf
        self.history: list[dict] = []
        if resume and (self.run_dir / "checkpoints" / "last.pt").exists():
            self._resume(self.run_dir / "checkpoints" / "last.pt")
        self.writer = None

    # --- state ----------------------------------------------------------------------------
    def _resume(self, path: Path) -> None:
        state = load_checkpoint(path, self.dist.device)
        self.agent.load_state_dict(state["model"])
        if self.optimizer is not None and state["optimizer"]:
            self.optimizer.load_state_dict(state["optimizer"])
        restore_rng(state["rng"], self.generator)
        extra = state["extra"]
        self.sampler.load(extra["sampler"])
        self.step, self.best = int(state["step"]), float(extra["best"])
        self.history = json.loads(extra["history"])

    def save(self, name: str) -> None:
        """Write ``checkpoints/<name>.pt`` (rank 0)."""
        if not self.dist.main:
            return
        extra = {"sampler": self.sampler.state(), "best": float(self.best), "history": json.dumps(self.history)}
        save_checkpoint(
            self.run_dir / "checkpoints" / f"{name}.pt", self.agent, self.optimizer, self.step, self.generator, extra
        )

    def _write_run_files(self) -> None:
        if not self.dist.main:
            return
        self.run_dir.mkdir(parents=True, exist_ok=True)
        write_json(self.run_dir / "config.json", to_dict(self.config), indent=1)
        write_json(self.run_dir / "vocab.json", self.vocab.words[3:])
        vocab = getattr(self.features, "vocab", None)
        if vocab is not None and hasattr(vocab, "write"):
            vocab.write(self.run_dir / "features.json")

    def log(self, record: dict) -> None:
        """Append a JSON line to ``train.log`` and the scalars to TensorBoard (rank 0)."""
        if not self.dist.main:
            return
        with open(self.run_dir / "train.log", "a", encoding="utf-8") as fh:
            fh.write(json.dumps(record) + "\n")
        if self.writer is not None:
            for key, value in record.items():
                if isinstance(value, int | float) and key != "iteration" and math.isfinite(value):
                    self.writer.add_scalar(key, value, record.get("iteration", self.step))

    # --- training -------------------------------------------------------------------------
    def train_step(self) -> dict[str, float]:
        """One optimisation step on the next batch (this rank's shard)."""
        t = self.config.train
        global_batch = self.sampler.next(t.batch_size * self.dist.world)
        episodes = [self.train_episodes[i] for i in distributed.shard(global_batch, self.dist)]
        loss, logs = self.model(self.env, episodes)
        if self.optimizer is not None:
            self.optimizer.zero_grad(set_to_none=True)
            loss.backward()
            if t.grad_clip > 0:
                logs["grad_norm"] = float(torch.nn.utils.clip_grad_norm_(self.agent.parameters(), t.grad_clip))
            self.optimizer.step()
        self.step += 1
        return logs

    def validate(self, final: bool = False) -> dict[str, dict[str, float]]:
        """Official metrics on every evaluation split (sharded over ranks); predictions written at the end."""
        t = self.config.train
        splits = list(t.eval_splits) or self.bench.eval_splits
        results = {}
        for split in splits:
            episodes = self.bench.episodes(split)
            if not final and t.eval_max_episodes > 0:
                episodes = episodes[: t.eval_max_episodes]
            elif final and 0 < t.final_eval_max_episodes < len(episodes):
                picks = np.linspace(0, len(episodes) - 1, t.final_eval_max_episodes).round().astype(int)
                episodes = [episodes[i] for i in picks]  # spread over every item of the split
            mine = distributed.shard(episodes, self.dist)
            desc = f"eval {split}" if self.dist.main and t.progress else None
            trajs = run_agent(self.agent, self.env, mine, t.eval_batch_size, desc)
            pairs = distributed.gather([(ep.group_index, tr) for ep, tr in zip(mine, trajs)], self.dist)
            results[split] = score_trajectories(self.bench.graphs, self.bench.splits[split], [tr for _, tr in pairs])
            if final and self.dist.main:
                write_submission([tr for g, tr in pairs if g == 0], self.run_dir / "predictions" / f"{split}.json")
        return results

    def _evaluate_and_keep_best(self, final: bool = False) -> dict:
        results = self.validate(final=final)
        record = {"iteration": self.step, "splits": results}
        self.history.append(record)
        flat = {f"{s}/{k}": v for s, m in results.items() for k, v in m.items() if isinstance(v, int | float)}
        self.log({"iteration": self.step, **flat})
        metric = flat.get(self.config.train.best_metric)
        if metric is None and flat:
            metric = next((v for k, v in flat.items() if k.endswith("/SFPL")), None)
        if metric is not None and math.isfinite(metric) and metric > self.best:
            self.best = metric
            self.save("best")
        return record

    def fit(self) -> dict:
        """Train to ``train.iterations`` (from a resumed step if any); returns the final metrics record."""
        t = self.config.train
        self._write_run_files()
        if self.dist.main and t.tensorboard:
            from torch.utils.tensorboard import SummaryWriter

            self.writer = SummaryWriter(str(self.run_dir / "tb"), purge_step=self.step or None)
        self.agent.train()
        bar = tqdm(
            total=t.iterations, initial=self.step, desc=f"train {self.config.agent_name}", unit="it",
            disable=not (self.dist.main and t.progress), dynamic_ncols=True,
        )  # fmt: skip
        started, done_eps = time.perf_counter(), 0
        while self.step < t.iterations:
            logs = self.train_step()
            done_eps += t.batch_size * self.dist.world
            logs["episodes_per_s"] = done_eps / max(time.perf_counter() - started, 1e-9)
            bar.update(1)
            bar.set_postfix(loss=f"{logs['loss']:.3f}", eps=f"{logs['episodes_per_s']:.1f}")
            self.log({"iteration": self.step, **logs})
            if t.eval_every > 0 and self.step % t.eval_every == 0 and self.step < t.iterations:
                self._evaluate_and_keep_best()
            if t.checkpoint_every > 0 and self.step % t.checkpoint_every == 0:
                self.save("last")
        bar.close()
        final = self._evaluate_and_keep_best(final=True)
        self.save("last")
        if self.dist.main:
            write_json(
                self.run_dir / "metrics.json", {"final": final, "best": self.best, "history": self.history}, indent=1
            )
            write_text(self.run_dir / "DONE", f"{self.step}\n")
        if self.writer is not None:
            self.writer.close()
        distributed.barrier(self.dist)
        return final


def load_run(run_dir: str | os.PathLike, checkpoint: str = "best") -> tuple[RunConfig, Vocab, dict | None]:
    """A run's config, vocabulary and checkpoint state (``best``, falling back to ``last``)."""
    from soonav.config import from_dict
    from soonav.io import read_json

    run_dir = Path(run_dir)
    config = from_dict(RunConfig, read_json(run_dir / "config.json"))
    vocab = Vocab(read_json(run_dir / "vocab.json"))
    path = run_dir / "checkpoints" / f"{checkpoint}.pt"
    if not path.exists():
        path = run_dir / "checkpoints" / "last.pt"
    return config, vocab, load_checkpoint(path) if path.exists() else None
