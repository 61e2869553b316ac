"""One training loop for every agent: batched rollouts, validation with the official metrics,
best and last checkpoints (exact resume), TensorBoard scalars, and a run directory (see
:mod:`soonav.training.run` for its layout and the rule for the run's model).

During training only validation splits are scored; the model is selected on the selection
split (``val_unseen_house``, ``val_unseen`` on R2R) by ``train.select_metric``. At the end
that model, ``best``, is scored once on every split with ground truth (test included) and
its predictions for every episode are written. With ``train.weight_average`` the model validated, selected
and saved is the moving average of the weights (:mod:`soonav.training.weight_average`).
"""

from __future__ import annotations

import json
import math
import signal
import time
from contextlib import AbstractContextManager, nullcontext
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from soonav.agents import channel_words, make_agent
from soonav.agents.base import Agent
from soonav.agents.text import build_vocab
from soonav.config import ConfigError, RunConfig, from_dict, to_dict
from soonav.data import Benchmark
from soonav.env import SoonEnv
from soonav.errors import DataError
from soonav.evaluation.submission import write_submission
from soonav.io import read_json, write_json, write_text
from soonav.training import distributed, memory
from soonav.training.checkpoint import load_checkpoint, restore_rng, save_checkpoint
from soonav.training.interrupt import GracefulStop, StopRequested
from soonav.training.run import run_agent
from soonav.training.run_lock import RunLock, prepare_run_folder, sweep_temporary
from soonav.training.weight_average import WeightAverage

#: Selection splits in order of preference: the first a benchmark has selects the run's model.
SELECTION_SPLITS = ("val_unseen_house", "val_unseen")


def selection_split(bench: Benchmark) -> str:
    """The split a run's model is selected on (never test); a benchmark without one is an error."""
    have = bench.eval_splits
    for name in SELECTION_SPLITS:
        if name in have:
            return name
    raise DataError(
        f"no split to select the run's model on ({' or '.join(SELECTION_SPLITS)} with targets; have "
        f"{', '.join(have) or 'none'})",
        file=str(bench.root / "FAO"),
    )


#: What may differ when a run is resumed (how long and how it is watched); everything else must match.
RESUMABLE_KEYS = {
    "out",
    "train.iterations",
    "train.progress",
    "train.tensorboard",
    "train.eval_every",
    "train.checkpoint_every",
    "train.checkpoint_minutes",
    "train.hold_freed_memory",
    "train.keep_every",
    "train.eval_max_episodes",
    "train.final_eval_max_episodes",
    "train.eval_batch_size",
    "train.threads",
    "train.device",
}


def check_resumable(saved: dict, config: RunConfig, file: Path) -> None:
    """A resumed run must be the run that was saved: a changed model, data or optimisation key is an error."""

    def flat(data: dict, prefix: str = "") -> dict:
        out = {}
        for k, v in data.items():
            out.update(flat(v, f"{prefix}{k}.") if isinstance(v, dict) else {f"{prefix}{k}": v})
        return out

    before, now = flat(to_dict(from_dict(RunConfig, saved))), flat(to_dict(config))
    changed = [k for k in now if k not in RESUMABLE_KEYS and before.get(k) != now[k]]
    if changed:
        k = changed[0]
        raise ConfigError(
            f"{file}: --resume continues the saved run, which has {k}={before.get(k)!r}, not {now[k]!r}"
            + (f" (and {len(changed) - 1} more key(s))" if len(changed) > 1 else "")
        )


def spread(episodes: list, limit: int) -> list:
    """At most ``limit`` episodes (0: all), evenly spread over the split so that every item is represented,
    not the first items' starts only."""
    if not 0 < limit < len(episodes):
        return episodes
    picks = np.linspace(0, len(episodes) - 1, limit).round().astype(int)
    return [episodes[i] for i in picks]


class EpisodeSampler:
    """Seeded epochs of shuffled episodes; the same global batches on every rank, then sharded."""

    def __init__(self, count: int, generator: np.random.Generator):
        if count <= 0:
            raise ValueError("an EpisodeSampler needs at least one episode")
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
        raise ConfigError(f"train.optimizer must be one of {', '.join(kinds)}, not '{t.optimizer}'")
    return kinds[t.optimizer](params, lr=t.lr, weight_decay=t.weight_decay)


def lr_factor(step: int, config: RunConfig) -> float:
    """The multiple of ``train.lr`` used by the update of 0-based iteration ``step``: linear warm-up over
    ``train.lr_warmup`` iterations, then ``train.lr_schedule`` (constant, or cosine / linear decay to 0 at
    ``train.iterations``). A function of the step alone, so a resumed run continues the same schedule (a
    resume with more iterations stretches what is left of a decay)."""
    t = config.train
    if step < t.lr_warmup:
        return (step + 1) / t.lr_warmup
    if t.lr_schedule == "constant":
        return 1.0
    span = max(t.iterations - t.lr_warmup, 1)
    progress = min((step - t.lr_warmup) / span, 1.0)
    if t.lr_schedule == "cosine":
        return 0.5 * (1.0 + math.cos(math.pi * progress))
    return 1.0 - progress


class Trainer:
    """Builds everything a run needs from a :class:`RunConfig` and trains (``fit``)."""

    def __init__(
        self, config: RunConfig, bench: Benchmark | None = None, resume: bool = False, overwrite: bool = False
    ):
        self.config = config
        t = config.train
        self.dist = distributed.init_distributed(t.device)
        if t.threads > 0:
            torch.set_num_threads(t.threads)
        if t.hold_freed_memory:
            memory.hold_freed_memory()
        torch.manual_seed(t.seed)
        self.generator = np.random.default_rng(t.seed)
        self.bench = bench or Benchmark.open(config.data, data_root=config.data_root or None)
        self.run_dir = Path(config.out or f"runs/{config.agent_name}-{Path(str(config.data)).name}-seed{t.seed}")
        self.selection = selection_split(self.bench)
        for split in t.eval_splits:
            self.bench.items(split)  # an unknown split fails now, not after training
        self.features = self.bench.features(config.features)
        self.train_episodes = self.bench.episodes("train")
        if not self.train_episodes:
            raise DataError("the train split has no episodes", file=str(self.bench.split_file("train")))
        self.lock = RunLock(self.run_dir)
        self.swept: list[Path] = []
        if self.dist.main:
            self.lock.acquire()
            try:
                prepare_run_folder(self.run_dir, resume, overwrite)
                if resume and (self.run_dir / "config.json").exists():
                    check_resumable(read_json(self.run_dir / "config.json"), config, self.run_dir / "config.json")
                self.swept = sweep_temporary(self.run_dir)
            except BaseException:
                self.lock.release()
                raise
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
        #: the weights evaluated and saved as the model (``train.weight_average``; None: the model's own)
        self.average = (
            WeightAverage(self.agent, t.weight_average) if t.weight_average > 0 and self.optimizer is not None else None
        )
        self.sampler = EpisodeSampler(len(self.train_episodes), self.generator)
        self.step = 0
        self.best = -math.inf
        self.best_step = -1
        self.history: list[dict] = []
        #: Training time of the kept work before this process (a resumed run's; None: a checkpoint without it).
        self.seconds_before: float | None = 0.0
        #: Training episodes so far, every rank's (the x of curves across batch sizes and ranks; None: the run was
        #: resumed from a checkpoint written before they were counted, so its count is unknown).
        self.episodes_trained: int | None = 0
        self.clock = time.perf_counter()  # when this process's part began (fit resets it)
        if resume:
            self._resume(self.run_dir / "checkpoints" / "last.pt")
        self.writer = None

    @property
    def seconds(self) -> float | None:
        """The run's own training time so far, across resumes (what its checkpoints hold, plus this process's);
        None for a run resumed from a checkpoint written before the time was kept (never a part called the whole)."""
        if self.seconds_before is None:
            return None
        return self.seconds_before + time.perf_counter() - self.clock

    # --- state ----------------------------------------------------------------------------
    def _resume(self, path: Path) -> None:
        state = load_checkpoint(path, self.dist.device)
        extra = state["extra"]
        if self.average is None:
            self.agent.load_state_dict(state["model"])
        elif "training_weights" not in extra:
            raise DataError("the checkpoint has no training weights beside its averaged model", file=str(path))
        else:  # the model is the average; the weights that train are kept beside it
            self.agent.load_state_dict(extra["training_weights"])
            self.average.load(state["model"], extra["average_updates"])
        if self.optimizer is not None and state["optimizer"]:
            self.optimizer.load_state_dict(state["optimizer"])
        restore_rng(state["rng"], self.generator)
        self.sampler.load(extra["sampler"])
        self.step, self.best = int(state["step"]), float(extra["best"])
        self.best_step = int(extra.get("best_step", -1))
        self.history = json.loads(extra["history"])
        before = extra.get("seconds")
        self.seconds_before = None if before is None else float(before)
        episodes = extra.get("episodes")
        self.episodes_trained = None if episodes is None else int(episodes)
        self._trim_log()

    def _trim_log(self) -> None:
        """Drop ``train.log`` records the resumed run will write again (after its step, or the final evaluation)."""
        log = self.run_dir / "train.log"
        if not self.dist.main or not log.exists():
            return
        keep = []
        for line in log.read_text(encoding="utf-8").splitlines():
            try:
                record = json.loads(line)
            except ValueError:
                continue  # a line cut by a kill
            if record.get("iteration", 0) <= self.step and not record.get("final"):
                keep.append(line + "\n")
        write_text(log, "".join(keep))

    def save(self, name: str) -> None:
        """Write ``checkpoints/<name>.pt`` (rank 0)."""
        if not self.dist.main:
            return
        extra = {
            "sampler": self.sampler.state(),
            "best": float(self.best),
            "best_step": int(self.best_step),
            "history": json.dumps(self.history),
            "seconds": self.seconds,
            "episodes": self.episodes_trained,
        }
        if self.average is not None:
            extra["training_weights"] = {k: v.detach().clone() for k, v in self.agent.state_dict().items()}
            extra["average_updates"] = self.average.updates
        with self.evaluated_weights():
            save_checkpoint(
                self.run_dir / "checkpoints" / f"{name}.pt",
                self.agent,
                self.optimizer,
                self.step,
                self.generator,
                extra,
            )

    def evaluated_weights(self) -> AbstractContextManager:
        """A block in which the agent holds the weights the run evaluates and saves (the average, if any)."""
        return self.average.applied(self.agent) if self.average is not None else nullcontext()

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
                if isinstance(value, int | float) and key not in ("iteration", "episodes") and math.isfinite(value):
                    self.writer.add_scalar(key, value, record.get("iteration", self.step))

    # --- training -------------------------------------------------------------------------
    def train_step(self) -> dict[str, float]:
        """One optimisation step on the next batch (this rank's shard)."""
        t = self.config.train
        global_batch = self.sampler.next(t.batch_size * self.dist.world)
        if self.episodes_trained is not None:
            self.episodes_trained += len(global_batch)
        episodes = [self.train_episodes[i] for i in distributed.shard(global_batch, self.dist)]
        if self.optimizer is None:  # nothing to train: the loss for the logs
            logs = self.model(self.env, episodes)[1]
        else:
            self.optimizer.zero_grad(set_to_none=True)
            if self.model is self.agent and isinstance(self.agent, Agent):  # its own way to the gradient (GBE: in
                logs = self.agent.backward(self.env, episodes)  # parts, a rollout's graph at a time)
            else:  # DistributedDataParallel (one forward, one backward), or another package's agent (a reference)
                loss, logs = self.model(self.env, episodes)
                loss.backward()
            logs["lr"] = t.lr * lr_factor(self.step, self.config)
            for group in self.optimizer.param_groups:
                group["lr"] = logs["lr"]
            if t.grad_clip > 0:
                logs["grad_norm"] = float(torch.nn.utils.clip_grad_norm_(self.agent.parameters(), t.grad_clip))
            self.optimizer.step()
            if self.average is not None:
                self.average.update(self.agent)
        self.step += 1
        return logs

    def training_splits(self) -> list[str]:
        """Splits scored during training: the configured ones, else every validation split (never test)."""
        splits = list(self.config.train.eval_splits) or [s for s in self.bench.eval_splits if s != "test"]
        return splits if self.selection in splits else [self.selection, *splits]

    def validate(self, splits: list[str] | None = None, final: bool = False) -> dict[str, dict[str, float]]:
        """Official metrics on ``splits`` (sharded over ranks); with ``final`` every split with ground truth,
        the run's predictions (every instruction group) written."""
        t = self.config.train
        if splits is None:
            splits = self.bench.eval_splits if final else self.training_splits()
        results = {}
        for split in splits:
            limit = t.final_eval_max_episodes if final else t.eval_max_episodes
            episodes = spread(self.bench.episodes(split), limit)
            mine = distributed.shard(episodes, self.dist)
            desc = f"eval {split}" if self.dist.main and t.progress else None
            trajs = distributed.gather(run_agent(self.agent, self.env, mine, t.eval_batch_size, desc), self.dist)
            results[split] = self.bench.score(split, trajs)
            if final and self.dist.main:
                write_submission(trajs, self.run_dir / "predictions" / f"{split}.json")
        return results

    def _evaluate_and_keep_best(self) -> dict:
        """Score the training splits (the evaluated weights); a new best on the selection split is saved as ``best``."""
        with self.evaluated_weights():
            results = self.validate()
        record = {"iteration": self.step, "splits": results}
        self.history.append(record)
        self._log_eval(results)
        metric = results[self.selection].get(self.config.train.select_metric)
        if metric is None or not math.isfinite(metric):
            raise DataError(
                f"selection metric {self.config.train.select_metric} is not finite on {self.selection}",
                file=str(self.bench.split_file(self.selection)),
            )
        if metric > self.best:
            self.best, self.best_step = metric, self.step
            self.save("best")
        return record

    def _log_eval(self, results: dict, final: bool = False) -> None:
        flat = {f"{s}/{k}": v for s, m in results.items() for k, v in m.items() if isinstance(v, int | float)}
        self.log({"iteration": self.step, **self._episodes_record(), **({"final": True} if final else {}), **flat})

    def _episodes_record(self) -> dict[str, int]:
        """``{"episodes": N}`` for a log record, the training episodes so far (nothing where the count is unknown)."""
        return {} if self.episodes_trained is None else {"episodes": self.episodes_trained}

    def final_evaluation(self) -> dict:
        """Select on the selection split (the last model too), then score the selected model, ``best``, once on
        every split with ground truth and write its predictions."""
        if self.best_step != self.step:
            self._evaluate_and_keep_best()
        self.save("last")
        distributed.barrier(self.dist)  # rank 0 wrote best.pt; every rank scores that model
        state = load_checkpoint(self.run_dir / "checkpoints" / "best.pt", self.dist.device)
        self.agent.load_state_dict(state["model"])
        results = self.validate(final=True)
        self._log_eval(results, final=True)
        selected = {
            "split": self.selection,
            "metric": self.config.train.select_metric,
            "value": self.best,
            "iteration": self.best_step,
        }
        return {"iteration": self.step, "model": "best", "selected": selected, "splits": results}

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
        started, done_eps, training_s = time.perf_counter(), 0, 0.0  # training_s: in train_step only
        self.clock = started
        saved = started  # when last.pt was last written
        # under torchrun the ranks agree after each iteration: a signal to any of them (torchrun passes one on to
        # all) stops every rank at that same iteration, none left waiting in a collective
        with GracefulStop() as stop:
            while self.step < t.iterations:
                stepped = time.perf_counter()
                logs = self.train_step()
                training_s += time.perf_counter() - stepped
                stopping = distributed.any_rank(stop.requested, self.dist)
                done_eps += t.batch_size * self.dist.world
                # the run's rate (validations and checkpoints included) and the training steps' own
                logs["episodes_per_s"] = done_eps / max(time.perf_counter() - started, 1e-9)
                logs["train_episodes_per_s"] = done_eps / max(training_s, 1e-9)
                bar.update(1)
                bar.set_postfix(
                    loss=f"{logs['loss']:.3f}", eps=f"{logs['episodes_per_s']:.1f}",
                    train_eps=f"{logs['train_episodes_per_s']:.1f}",
                )  # fmt: skip
                self.log({"iteration": self.step, **self._episodes_record(), **logs})
                if t.eval_every > 0 and self.step % t.eval_every == 0 and self.step < t.iterations:
                    self._evaluate_and_keep_best()
                due = t.checkpoint_every > 0 and self.step % t.checkpoint_every == 0
                late = t.checkpoint_minutes > 0 and time.perf_counter() - saved >= 60.0 * t.checkpoint_minutes
                if due or late or stopping:
                    self.save("last")
                    saved = time.perf_counter()
                if t.keep_every > 0 and self.step % t.keep_every == 0:
                    self.save(f"iter_{self.step}")
                if stopping:
                    bar.close()
                    signum = stop.signum or signal.SIGTERM  # a rank told by another: as if signalled itself
                    if self.dist.main:
                        print(
                            f"{self.run_dir}: stopped by signal {signum} at iteration {self.step} of "
                            f"{t.iterations}; checkpoints/last.pt holds it (--resume continues)", flush=True,
                        )  # fmt: skip
                    if self.writer is not None:
                        self.writer.close()
                    distributed.barrier(self.dist)  # rank 0's last.pt is written before any rank leaves
                    self.lock.release()
                    raise StopRequested(signum)
        bar.close()
        final = self.final_evaluation()
        if self.dist.main:
            record = {"final": final, "best": self.best, "selected": final["selected"], "history": self.history}
            write_json(self.run_dir / "metrics.json", record | {"seconds": self.seconds}, indent=1)
            write_text(self.run_dir / "DONE", f"{self.step}\n")
        if self.writer is not None:
            self.writer.close()
        distributed.barrier(self.dist)
        self.lock.release()
        return final
