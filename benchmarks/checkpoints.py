"""Does longer training hold up? Score checkpoints of one run on one split, with intervals and paired differences.

A run trained with ``train.keep_every=N`` keeps ``checkpoints/iter_<k N>.pt`` along the way (else only
``best.pt`` and ``last.pt``: copies of ``last.pt`` taken while it trains serve too). Each checkpoint is scored with
the official metrics on the same episodes (``--episodes`` spread over the split, as the trainer's final
evaluation spreads them); intervals are the reports' bootstrap over objects (``ci95``) and the one that draws the
houses first (``ci95_houses``), and every checkpoint is compared with the first (or ``--against`` an iteration) by
a paired bootstrap (``separated``: its 95% interval excludes zero; ``separated_houses`` the houses-first one's).

A checkpoint may come from another run on the same benchmark (its own run folder, two levels up, gives the agent)
and may carry evaluation-time overrides after ``@`` (``iter_1500.pt@agent.return_to_best_stop=false``); an agent
with no weights takes ``agent:NAME`` instead (``agent:explorer``, the hand-written floor, on RUN_DIR's benchmark,
features and config, overrides after ``@`` as for a checkpoint). With any of these the rows keep the command line's
order and the first is the reference.

Each row also splits SR into search and recognition (``StopRecord``): ``reached``, the episodes whose agent made a
decision on a success viewpoint; ``picked``, of those, the episodes whose highest STOP probability among the
visited nodes was on one (what DUET's end of an episode stops on); ``AUC``, within an episode, the chance that a
visited success node's STOP probability beats a visited other node's; ``cue``, a reference for ``picked`` on the same
visited nodes: whether the one whose views show the target's category largest (its channel in the view features, as
the detector reports it; a diagnostic that reads the target's name) is a success, defined where that category is a
channel, and ``picked_minus_cue`` on the episodes with both, paired. Intervals resample objects. And where the metres
go (``limit``): the share of episodes that ran to ``env.max_steps`` decisions without their own STOP, and the TL of
those and of the others.

    .venv/bin/python benchmarks/checkpoints.py RUN_DIR {CHECKPOINT.pt|agent:NAME}[@key=value,...]... [--split val_unseen_house]
        [--episodes 3550] [--against ITERATION] [--out checkpoints.json]
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import NamedTuple

import numpy as np

from soonav.agents import AGENTS, channel_words, learns, make_agent
from soonav.agents.base import Agent
from soonav.agents.best_stop import stop_probability
from soonav.config import apply_overrides
from soonav.data.benchmark import Benchmark
from soonav.datasets.episode import Episode
from soonav.env import Observation, SoonEnv
from soonav.evaluation.intervals import bootstrap_ci, house_of, paired_difference_ci, paired_difference_ci_houses
from soonav.evaluation.metrics import soon_score
from soonav.experiments.report import EPISODE_FIELDS, object_key
from soonav.io import write_json
from soonav.training.checkpoint import load_checkpoint
from soonav.training.run import Run, run_agent
from soonav.training.trainer import spread

METRICS = {m: EPISODE_FIELDS[m] for m in ("SR", "SPL", "SFPL")}


class Decision(NamedTuple):
    """One greedy decision: the node it was made at, its STOP probability, whether the node is a success."""

    node: int
    p_stop: float
    success: bool


class StopRecord:
    """Per greedy episode, every decision in order (``decisions``) and the STOP probability of the agent's latest
    decision at each node it decided on (``nodes``), with whether that node is a success (the official rule,
    :meth:`SoonEnv.success`)."""

    def __init__(self, env: SoonEnv):
        self.env = env
        self.nodes: dict[str, dict[int, tuple[float, bool]]] = {}
        self.decisions: dict[str, list[Decision]] = {}
        #: per episode, per node decided on, the largest share of a view its target's category channel holds
        #: (episodes whose category is no channel, or features without channels: none)
        self.cues: dict[str, dict[int, float]] = {}
        vocab = getattr(env.features, "vocab", None) if env is not None else None
        self.categories = getattr(vocab, "categories", None)  # object-semantic features: their category block

    def cue(self, episode: Episode, node: int) -> float | None:
        """The largest view share of ``episode``'s target category at ``node`` (None: the category is no channel)."""
        name = next((t.obj_name for t in episode.targets if t.obj_name), "")
        channel = self.categories.index(name) if self.categories is not None and name else 0
        if channel == 0:  # the unknown slot
            return None
        return float(
            self.env.features(episode.scan, self.env.graphs.get(episode.scan).viewpoints[node])[:, channel].max()
        )

    @contextmanager
    def watching(self, agent: Agent) -> Iterator[None]:
        """Record every decision ``agent`` makes in ``self.env`` while the block runs."""
        original = agent.step

        def step(obs: Observation):
            out = original(obs)
            if out.logits is not None:
                p_stop = stop_probability(out.logits)
                hit = self.env.success()
                for b in np.flatnonzero(~obs.done):
                    key = obs.episodes[b].episode_id
                    decision = Decision(int(obs.node[b]), float(p_stop[b]), bool(hit[b]))
                    self.nodes.setdefault(key, {})[decision.node] = (decision.p_stop, decision.success)
                    self.decisions.setdefault(key, []).append(decision)
                    cue = self.cue(obs.episodes[b], decision.node)
                    if cue is not None:
                        self.cues.setdefault(key, {})[decision.node] = cue
            return out

        agent.step = step  # an instance attribute shadows the method
        try:
            yield
        finally:
            del agent.step

    def episode(self, episode_id: str) -> dict[str, float]:
        """``reached`` (1/0), and where defined ``picked`` and ``cue`` (1/0) and ``AUC`` (ties count a half), of one
        episode."""
        by_node = self.nodes.get(episode_id, {})
        nodes = list(by_node.values())
        hits = [p for p, hit in nodes if hit]
        out = {"reached": float(bool(hits))}
        if hits:
            out["picked"] = float(max(nodes, key=lambda n: n[0])[1])  # the first visited among equals
            cues = self.cues.get(episode_id)
            if cues:
                out["cue"] = float(by_node[max(cues, key=lambda node: cues[node])][1])  # the first visited among equals
            others = [p for p, hit in nodes if not hit]
            if others:
                a, b = np.array(hits)[:, None], np.array(others)[None, :]
                out["AUC"] = float(((a > b) + 0.5 * (a == b)).mean())
        return out


RECOGNITION = ("reached", "picked", "AUC", "cue")


#: The prefix of a command-line entry naming an agent without weights instead of a checkpoint.
UNTRAINED = "agent:"


def entry(text: str | Path, run_dir: Path) -> tuple[Path, Path, tuple[str, ...]]:
    """A command-line checkpoint ``PATH[@key=value,...]``: its path, its run folder (the checkpoint's own when it
    has a config, else ``run_dir``) and its overrides. An ``agent:NAME`` entry runs on ``run_dir``."""
    path, _, sets = str(text).partition("@")
    own = Path(path).resolve().parent.parent
    keep = not path.startswith(UNTRAINED) and (own / "config.json").exists()
    return Path(path), own if keep else run_dir, tuple(s for s in sets.split(",") if s)


def untrained_agent(name: str, loaded: Loaded) -> Agent:
    """An agent without weights (``agent:NAME``) on ``loaded``'s features, with its run's config."""
    if name not in AGENTS or learns(name):
        untrained = ", ".join(n for n in AGENTS if not learns(n))
        raise SystemExit(f"{UNTRAINED}{name}: not an agent without weights (one of: {untrained}); give a checkpoint")
    cfg, features = loaded.run.config, loaded.env.features
    return make_agent(name, cfg.agent, loaded.run.vocab, features.dim, cfg.env.angle_dim, channel_words(features))


class Loaded(NamedTuple):
    """What scoring a checkpoint needs: its run (the overrides applied to its config), benchmark, agent (weights
    still to load), environment, the chosen episodes of the split and the split's items by instruction id."""

    run: Run
    bench: Benchmark
    agent: Agent
    env: SoonEnv
    episodes: list[Episode]
    items: dict


def load(run: Run, run_dir: Path, sets: tuple[str, ...], split: str, episodes: int) -> Loaded:
    """The benchmark, agent and environment of ``run_dir`` (``run`` itself when it is that folder and ``sets`` is
    empty; else opened with ``sets`` applied to its own config) and ``episodes`` spread over ``split`` (0: all)."""
    same = run_dir.resolve() == run.dir.resolve() and not sets
    other = run if same else Run.open(run_dir)  # its own config: overrides apply in place
    apply_overrides(other.config, sets)
    bench = other.benchmark()
    features = other.features(bench)
    agent = other.agent("last", features)
    env = SoonEnv(bench.graphs, features, other.config.env)
    chosen = spread(bench.episodes(split), episodes)
    return Loaded(other, bench, agent, env, chosen, {it.instr_id: it for it in bench.items(split)})


def score(run: Run, checkpoints: list, split: str, episodes: int) -> list[dict]:
    """Per checkpoint (a path or ``PATH@key=value,...``; see :func:`entry`): its iteration, SR, SPL and SFPL (%) with
    95% intervals, TL, and the per-object values, every one on the same episodes of ``split``."""
    loaded: dict[tuple[Path, tuple[str, ...]], Loaded] = {}
    ids = None
    out = []
    for text in checkpoints:
        path, run_dir, sets = entry(text, run.dir)
        key = (run_dir.resolve(), sets)
        if key not in loaded:
            loaded[key] = load(run, run_dir, sets, split, episodes)
        _, bench, agent, env, chosen, items = loaded[key]
        these = [ep.episode_id for ep in chosen]
        if ids is not None and these != ids:
            raise SystemExit(f"{text}: its run's benchmark gives other {split} episodes than the first checkpoint's")
        ids = these
        if str(path).startswith(UNTRAINED):
            agent, step = untrained_agent(str(path)[len(UNTRAINED) :], loaded[key]), 0
        else:
            state = load_checkpoint(path)
            agent.load_state_dict(state["model"])
            step = int(state["step"])
        start = time.perf_counter()
        record = StopRecord(env)
        with record.watching(agent):
            trajectories = run_agent(agent, env, chosen, 64)
        by_episode = {ep.episode_id: record.episode(ep.episode_id) for ep in chosen}
        recognition: dict[str, dict[tuple, list[float]]] = {m: {} for m in RECOGNITION}
        for ep in chosen:
            for metric, value in by_episode[ep.episode_id].items():
                recognition[metric].setdefault(object_key(items[ep.item_id]), []).append(100.0 * value)
        values: dict[str, dict[tuple, list[float]]] = {m: {} for m in METRICS}
        lengths = []
        for t in trajectories:
            item = items[t.item_id]
            s = soon_score(bench.graphs.get(item.scan), item, t)
            lengths.append(float(s.trajectory_length))
            for metric, field in METRICS.items():
                values[metric].setdefault(object_key(item), []).append(100.0 * float(getattr(s, field)))
        row = {"checkpoint": str(text), "iteration": step, "episodes": len(trajectories)}
        row.update(summarise(values))
        row["by_house"] = by_house(values)
        row["TL"] = sum(lengths) / len(lengths)
        row["limit"] = decision_limit(record, chosen, lengths, env.config.max_steps)
        for metric, by_object in recognition.items():
            flat = [v for vs in by_object.values() for v in vs]
            mean = sum(flat) / len(flat) if flat else float("nan")
            row[metric] = {"mean": mean, "ci95": list(bootstrap_ci(by_object)), "episodes": len(flat)}
        row["picked_minus_cue"] = picked_against_cue(by_episode, chosen, items)
        row["values"] = values
        print(
            f"{text}: iteration {row['iteration']:6d}: SR {row['SR']['mean']:5.1f} {fmt(row['SR']['ci95'])} (houses "
            f"{fmt(row['SR']['ci95_houses'])})  SPL {row['SPL']['mean']:5.1f} {fmt(row['SPL']['ci95'])} (houses "
            f"{fmt(row['SPL']['ci95_houses'])})  SFPL {row['SFPL']['mean']:5.1f}  TL {row['TL']:6.1f} m  "
            f"({time.perf_counter() - start:.0f} s)\n    "
            + "  ".join(f"{m} {row[m]['mean']:5.1f} {fmt(row[m]['ci95'])} ({row[m]['episodes']})" for m in RECOGNITION)
            + "  picked minus cue {difference:+.1f} [{ci95[0]:+.1f}, {ci95[1]:+.1f}] ({episodes})".format(
                **row["picked_minus_cue"]
            )
            + "\n    "
            + "at the decision limit {share:.0f}% (TL {tl_limit:.1f} m), by their own STOP TL {tl_own:.1f} m".format(
                **row["limit"]
            )
            + "\n    by house (SR / SPL, episodes): "
            + "  ".join(f"{h} {c['SR']:.1f} / {c['SPL']:.1f} ({c['episodes']})" for h, c in row["by_house"].items()),
            flush=True,
        )
        out.append(row)
    return out


def picked_against_cue(by_episode: dict[str, dict[str, float]], chosen: list[Episode], items: dict) -> dict:
    """``picked`` minus ``cue`` (percentage points) on the episodes where both are defined (reached, the target's
    category a channel), with the paired bootstrap interval over objects."""
    picked: dict[tuple, list[float]] = {}
    cue: dict[tuple, list[float]] = {}
    for ep in chosen:
        row = by_episode[ep.episode_id]
        if "cue" in row:
            key = object_key(items[ep.item_id])
            picked.setdefault(key, []).append(100.0 * row["picked"])
            cue.setdefault(key, []).append(100.0 * row["cue"])
    out = paired_difference_ci(picked, cue)
    return {**out, "episodes": sum(len(v) for v in cue.values())}


def decision_limit(record: StopRecord, chosen: list[Episode], lengths: list[float], max_steps: int) -> dict[str, float]:
    """Where the metres go: the share (%) of the ``chosen`` episodes (TL ``lengths``, in their order) that ran to
    ``env.max_steps`` decisions without stopping (DUET's end walks those back at their last decision) and the mean
    TL of those and of the ones that stopped."""
    at_limit = np.array([len(record.decisions.get(ep.episode_id, [])) >= max_steps for ep in chosen])
    tl = np.array(lengths)

    def mean(x: np.ndarray) -> float:
        return float(x.mean()) if x.size else float("nan")

    return {"share": 100.0 * mean(at_limit), "tl_limit": mean(tl[at_limit]), "tl_own": mean(tl[~at_limit])}


def summarise(values: dict[str, dict[tuple, list[float]]]) -> dict[str, dict]:
    """Per metric, the mean over episodes and the 95% bootstrap intervals of ``values`` (per metric, per object, its
    episodes' values): over objects (``ci95``) and over houses, then their objects (``ci95_houses``)."""
    out = {}
    for metric, by_object in values.items():
        flat = [v for vs in by_object.values() for v in vs]
        out[metric] = {
            "mean": sum(flat) / len(flat),
            "ci95": list(bootstrap_ci(by_object)),
            "ci95_houses": list(bootstrap_ci(by_object, group_of=house_of)),
        }
    return out


def by_house(values: dict[str, dict[tuple, list[float]]]) -> dict[str, dict[str, float]]:
    """Per house (the object keys' scan), its episodes' count and per metric their mean: the spread that the
    houses-first interval holds, house by house."""
    out: dict[str, dict[str, float]] = {}
    for metric, by_object in values.items():
        pooled: dict[str, list[float]] = {}
        for key, vs in by_object.items():
            pooled.setdefault("/".join(map(str, house_of(key))), []).extend(vs)
        for house, vs in sorted(pooled.items()):
            out.setdefault(house, {"episodes": len(vs)})[metric] = sum(vs) / len(vs)
    return out


def fmt(ci: list[float]) -> str:
    """An interval as ``[lo, hi]`` with one decimal."""
    return f"[{ci[0]:.1f}, {ci[1]:.1f}]"


def difference_text(d: dict) -> str:
    """A paired difference (points) with its objects' interval and, when it has one, its houses-first one."""

    def part(ci: list[float], separated: bool) -> str:
        return f"[{ci[0]:+.1f}, {ci[1]:+.1f}] ({'separated' if separated else 'not separated'})"

    text = f"{d['difference']:+.1f} {part(d['ci95'], d['separated'])}"
    if "ci95_houses" in d:
        text += f"; houses first {part(d['ci95_houses'], d['separated_houses'])}"
    return text


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run", type=Path)
    parser.add_argument("checkpoints", nargs="+", help="checkpoint paths or agent:NAME, each optionally @key=value,...")
    parser.add_argument("--split", default="val_unseen_house")
    parser.add_argument("--episodes", type=int, default=0, help="episodes spread over the split (0: every one)")
    parser.add_argument(
        "--against", type=int, default=None, help="compare with this iteration's checkpoint (the first)"
    )
    parser.add_argument("--out", type=Path, default=None, help="write the rows and differences as JSON")
    args = parser.parse_args()
    rows = score(Run.open(args.run), args.checkpoints, args.split, args.episodes)
    if not any(
        "@" in str(c) or str(c).startswith(UNTRAINED) or entry(c, args.run)[1].resolve() != args.run.resolve()
        for c in args.checkpoints
    ):
        rows.sort(key=lambda r: r["iteration"])  # one run's checkpoints: in training order
    first = rows[0] if args.against is None else next((r for r in rows if r["iteration"] == args.against), None)
    if first is None:
        parser.error(f"no checkpoint of iteration {args.against} among {[r['iteration'] for r in rows]}")
    diffs = []
    for row in (r for r in rows if r is not first):
        for metric in METRICS:
            d = paired_difference_ci_houses(row["values"][metric], first["values"][metric])
            diffs.append({"iteration": row["iteration"], "against": first["iteration"], "metric": metric, **d})
            diffs[-1].update(checkpoint=row["checkpoint"], reference=first["checkpoint"])
            print(f"{metric} {row['checkpoint']} minus {first['checkpoint']}: {difference_text(d)}")
    if args.out:
        summary = [{k: v for k, v in r.items() if k != "values"} for r in rows]
        write_json(args.out, {"run": str(args.run), "split": args.split, "checkpoints": summary, "differences": diffs})
        print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
