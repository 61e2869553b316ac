"""Training episodes per second for each agent on fao-synth (or ``--data``), and peak memory (one process per run).

Counts training episodes (batch size x iterations, after warm-up) over wall time; each
iteration is the agent's full training pass through the trainer (e.g. GBE: a teacher-forced IL
rollout plus a sampled rollout for A2C and GE, backward, optimiser step). Peak RSS is the process
maximum.

The reference is the same model as committed at 6a83043, frozen in ``benchmarks/reference``
(per-step rollouts with autograd, dense view and candidate layers, packed language LSTM,
Python loops in the graph memory), loaded with the same weights; the two are timed in
alternating runs on the same machine, and the ratio is of their medians.

    .venv/bin/python benchmarks/train.py [--agents gbe rcm ...] [--iterations 10] [--batch 16] [--threads 1] [--repeats 2]
        [--weights RUN/checkpoints/best.pt]   # a trained model: the long episodes of real training
        [--data fao-reverie]                  # real houses (longer episodes, bigger graphs; needs SOONAV_DATA)
        [--warmup 15]                         # untimed iterations first (real houses: they load the scans)
        [--ranks 2]                           # data parallel instead: N torchrun ranks of batch/N episodes each
        [--texts-first]                       # encode every training instruction's MiniLM tokens before timing: the
                                              # steady state of a run past its first pass over the texts
                                              # against one process of the whole batch (same code, same episodes
                                              # per update; the 6a83043 reference is not run)
        [--set train.hold_freed_memory=false] # glibc's default malloc (freed large blocks unmapped, faulted in
                                              # again the next step): the A/B of soonav.training.memory
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import torch

from soonav.agents import AGENTS, channel_words, language, learns
from soonav.agents.text import instruction_text
from soonav.config import RunConfig, apply_overrides

REFERENCE = Path(__file__).resolve().parent  # holds the ``reference`` package (the agents at 6a83043)


def reference_agents() -> dict:
    """The frozen 6a83043 package's agents by name (the others are timed alone)."""
    sys.path.insert(0, str(REFERENCE))
    import reference as ref  # noqa: PLC0415

    return ref.AGENTS


def default_agents() -> list[str]:
    """Every agent that trains, the speaker aside; the graph transformer when its MiniLM is installed."""
    return [a for a in AGENTS if learns(a) and a != "speaker" and (a != "graph_transformer" or language.available())]


def measure(
    agent: str,
    iterations: int,
    batch: int,
    threads: int,
    reference: bool,
    overrides: list[str],
    warmup: int = 2,
    weights: str = "",
    data: str = "fao-synth",
    texts_first: bool = False,
) -> dict:
    """Episodes per second of ``agent`` (or its 6a83043 reference) training on ``data``, and peak RSS;
    ``texts_first``: the agent's pretrained text encoder (if it has one) has every training instruction cached."""
    from soonav.training.checkpoint import load_checkpoint
    from soonav.training.trainer import Trainer, make_optimizer

    cfg = apply_overrides(
        RunConfig(agent_name=agent, data=data, out=tempfile.mkdtemp(prefix="soonav-bench-train-")),
        [f"train.batch_size={batch}", f"train.threads={threads}", "train.progress=false", "train.tensorboard=false",
         # the 6a83043 code ran under glibc's default malloc (``--set`` may still say otherwise)
         *(["train.hold_freed_memory=false"] if reference else []), *overrides],
    )  # fmt: skip
    trainer = Trainer(cfg)
    if weights:  # a trained model walks the long episodes real training does; a fresh one stops early
        trainer.agent.load_state_dict(load_checkpoint(weights)["model"])
    if reference:
        state = trainer.agent.state_dict()
        trainer.agent = reference_agents()[agent](
            cfg.agent,
            trainer.vocab,
            trainer.features.dim,
            trainer.env.config.angle_dim,
            channel_words(trainer.features),
        )
        trainer.agent.load_state_dict(state, strict=False)  # parts added since 6a83043 stay out
        trainer.model = trainer.agent
        trainer.optimizer = make_optimizer(list(trainer.agent.parameters()), cfg)
    trainer.run_dir.mkdir(parents=True, exist_ok=True)
    text = getattr(trainer.agent, "text", None)
    if texts_first and text is not None:  # the per-text cache a run holds once it has seen each instruction
        text.tokens(sorted({instruction_text(ep, cfg.agent.granularity) for ep in trainer.train_episodes}, key=len))
    for _ in range(warmup):
        trainer.train_step()
    faults = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    start = time.perf_counter()
    for _ in range(iterations):
        trainer.train_step()
    seconds = time.perf_counter() - start
    usage = resource.getrusage(resource.RUSAGE_SELF)
    peak_mb = usage.ru_maxrss / 1024
    shutil.rmtree(cfg.out, ignore_errors=True)  # a folder of its own: two benchmarks at once don't share a run lock
    world = trainer.dist.world  # under torchrun every rank trains ``batch`` episodes per update
    return {
        "episodes_per_s": iterations * batch * world / seconds,
        "seconds": seconds,
        "peak_rss_mb": peak_mb,
        "minor_faults_per_iteration": (usage.ru_minflt - faults) / max(iterations, 1),  # pages mapped in again
    }


def run_one(agent: str, reference: bool, args: argparse.Namespace, ranks: int = 1) -> dict:
    """:func:`measure` in a fresh process (a clean peak RSS), or in ``ranks`` torchrun processes of
    ``args.batch // ranks`` episodes each (rank 0 reports; its peak RSS is one rank's)."""
    launch = [sys.executable]
    if ranks > 1:
        with socket.socket() as sock:
            sock.bind(("127.0.0.1", 0))
            port = sock.getsockname()[1]
        launch += ["-m", "torch.distributed.run", f"--nproc_per_node={ranks}", f"--master_port={port}"]
    cmd = [
        *launch,
        __file__,
        "--one",
        agent,
        "--iterations",
        str(args.iterations),
        "--batch",
        str(args.batch // ranks),
        "--threads",
        str(args.threads),
        "--weights",
        args.weights,
        "--data",
        args.data,
        "--warmup",
        str(args.warmup),
        *(["--texts-first"] if args.texts_first else []),
        "--set",
        *args.overrides,
    ]
    cmd += ["--reference"] if reference else []
    out = subprocess.run(cmd, capture_output=True, text=True, check=True).stdout.strip().splitlines()[-1]
    return json.loads(out)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--agents", nargs="*", default=default_agents())
    parser.add_argument("--iterations", type=int, default=10)
    parser.add_argument("--batch", type=int, default=16)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--repeats", type=int, default=2, help="alternating runs of each implementation")
    parser.add_argument("--set", nargs="*", default=[], dest="overrides", help="config overrides for both")
    parser.add_argument(
        "--weights", default="", help="a trained run's checkpoint (e.g. RUN/checkpoints/best.pt) for both: episodes as "
        "long as in real training (a fresh model's first iterations end early and time too fast)",
    )  # fmt: skip
    parser.add_argument("--data", default="fao-synth", help="the benchmark to train on (fao-reverie: real houses)")
    parser.add_argument(
        "--warmup", type=int, default=2, help="iterations before the timing (real houses: the first ones also load "
        "the scans' features, e.g. 15 at batch 64 times the steady state)",
    )  # fmt: skip
    parser.add_argument("--ranks", type=int, default=1, help="time N data-parallel ranks against one process")
    parser.add_argument(
        "--texts-first", action="store_true", help="encode every training instruction's pretrained-language tokens "
        "before timing (a run's cache after its first pass over the texts; the graph transformer's MiniLM)",
    )  # fmt: skip
    parser.add_argument("--one", default=None, help=argparse.SUPPRESS)
    parser.add_argument("--reference", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.one:
        torch.manual_seed(0)
        result = measure(args.one, args.iterations, args.batch, args.threads, args.reference, args.overrides,
                         warmup=args.warmup, weights=args.weights, data=args.data, texts_first=args.texts_first)  # fmt: skip
        if int(os.environ.get("RANK", "0")) == 0:
            print(json.dumps(result))
        return
    if args.ranks > 1:
        if args.batch % args.ranks:
            parser.error(f"--batch {args.batch} does not split into {args.ranks} ranks")
        print(
            f"{'agent':18s} {'1 process':>10s} {f'{args.ranks} ranks':>10s} {'ratio':>6s} (episodes/s, batch {args.batch})"
        )
        for agent in args.agents:
            runs: dict[int, list[dict]] = {1: [], args.ranks: []}
            for _ in range(args.repeats):
                for ranks in runs:
                    runs[ranks].append(run_one(agent, False, args, ranks))
            one, many = (statistics.median(r["episodes_per_s"] for r in runs[x]) for x in runs)
            print(f"{agent:18s} {one:10.1f} {many:10.1f} {many / one:5.2f}x", flush=True)
        return
    print(f"{'agent':18s} {'episodes/s':>10s} {'6a83043':>10s} {'ratio':>6s} {'peak RSS':>9s} {'(ref)':>7s}")
    has_reference = reference_agents()
    for agent in args.agents:
        kinds = (False, True) if agent in has_reference else (False,)
        runs: dict[bool, list[dict]] = {kind: [] for kind in kinds}
        for _ in range(args.repeats):
            for reference in kinds:
                runs[reference].append(run_one(agent, reference, args))
        fast = statistics.median(r["episodes_per_s"] for r in runs[False])
        rss = max(r["peak_rss_mb"] for r in runs[False])
        if True not in runs:  # no 6a83043 form (an agent added since)
            print(f"{agent:18s} {fast:10.1f} {'-':>10s} {'-':>6s} {rss:7.0f} MB {'-':>7s}", flush=True)
            continue
        ref = statistics.median(r["episodes_per_s"] for r in runs[True])
        ref_rss = max(r["peak_rss_mb"] for r in runs[True])
        print(f"{agent:18s} {fast:10.1f} {ref:10.1f} {fast / ref:5.2f}x {rss:7.0f} MB {ref_rss:5.0f} MB", flush=True)


if __name__ == "__main__":
    main()
