"""Training episodes per second for each agent on fao-synth, and peak memory (one process per agent).

Counts training episodes (batch size x iterations, after warm-up) over wall time; each
iteration is the agent's full training pass (e.g. GBE: a teacher-forced IL rollout plus a
sampled rollout for A2C and GE, backward, RMSProp step). Peak RSS is the process maximum.

The reference for GBE is the same model with its graph planner written the way research
code usually is: per episode, Python dicts of node features, ``torch.stack`` of a list per
episode, an adjacency built from an edge set and one GCN call per episode (same maths).

    .venv/bin/python benchmarks/train.py [--agents gbe rcm ...] [--iterations 10] [--batch 16] [--threads 1]
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import time

import numpy as np
import torch

from soonav.agents import AGENTS, channel_words
from soonav.agents.gbe import GBE, Plan, candidate_positions
from soonav.agents.graph_planner import graph_output
from soonav.config import RunConfig, apply_overrides
from soonav.env import Observation


class PerEpisodeGBE(GBE):
    """GBE with a per-episode, list-of-tensors graph planner (the peer-style reference)."""

    name = "gbe_reference"

    def reset(self, episodes) -> None:
        super().reset(episodes)
        self.graphs = [{"slots": {}, "visited": {}, "seen": {}, "edges": set(), "pos": {}} for _ in episodes]

    def plan(self, obs: Observation, own: torch.Tensor, cands: torch.Tensor) -> Plan:
        where = candidate_positions(obs)
        outs, all_nodes, fronts, feats_list, travel, current = [], [], [], [], [], []
        for b, g in enumerate(self.graphs):
            if not obs.done[b]:
                cur = int(obs.node[b])
                g["slots"].setdefault(cur, len(g["slots"]))
                g["visited"][cur] = own[b]
                g["pos"][cur] = obs.position[b]
                for k, c in enumerate(obs.cand_node[b].tolist()):
                    if c < 0:
                        continue
                    g["slots"].setdefault(c, len(g["slots"]))
                    g["seen"].setdefault(c, []).append(cands[b, k])
                    g["edges"].add((min(cur, c), max(cur, c)))
                    g["pos"][c] = where[b, k]
                g["current"] = cur
            nodes = sorted(g["slots"], key=g["slots"].get)
            feats = torch.stack(
                [g["visited"][n] if n in g["visited"] else torch.stack(g["seen"][n]).mean(0) for n in nodes]
            )
            n = len(nodes)
            adj = torch.eye(n)
            for a, c in g["edges"]:
                adj[g["slots"][a], g["slots"][c]] = adj[g["slots"][c], g["slots"][a]] = 1.0
            adj = adj / adj.sum(1, keepdim=True)
            m = self.gcn(feats[None], adj[None])[0]
            cur = g["current"]
            local = torch.zeros(n, dtype=torch.bool)
            local[g["slots"][cur]] = True
            for a, c in g["edges"]:
                if cur in (a, c):
                    local[g["slots"][c if a == cur else a]] = True
            outs.append(graph_output(m[None], local[None])[0])
            all_nodes.append(nodes)
            fronts.append([n_ not in g["visited"] for n_ in nodes])
            feats_list.append(feats)
            travel.append([float(np.linalg.norm(g["pos"][n_] - g["pos"][cur])) for n_ in nodes])
            current.append(g["slots"][cur])
        width = max(len(x) for x in all_nodes)
        return Plan(
            graph=torch.stack(outs),
            features=torch.stack([torch.cat([f, f.new_zeros(width - len(f), f.shape[1])]) for f in feats_list]),
            frontier=torch.tensor([f + [False] * (width - len(f)) for f in fronts]),
            travel=torch.tensor([t + [0.0] * (width - len(t)) for t in travel]),
            current=torch.tensor(current),
            slots=np.array([x + [-1] * (width - len(x)) for x in all_nodes], dtype=np.int64),
        )


def measure(agent: str, iterations: int, batch: int, threads: int, warmup: int = 2) -> dict:
    """Episodes per second of ``agent`` training on fao-synth, and this process's peak RSS."""
    from soonav.training.trainer import Trainer

    reference = agent == "gbe_reference"
    cfg = apply_overrides(
        RunConfig(agent_name="gbe" if reference else agent, data="fao-synth", out="/tmp/soonav-bench-train"),
        [f"train.batch_size={batch}", f"train.threads={threads}", "train.progress=false", "train.tensorboard=false"],
    )
    trainer = Trainer(cfg)
    if reference:
        state = trainer.agent.state_dict()
        trainer.agent = PerEpisodeGBE(
            cfg.agent,
            trainer.vocab,
            trainer.features.dim,
            trainer.env.config.angle_dim,
            channel_words(trainer.features),
        )
        trainer.agent.load_state_dict(state)
        trainer.model = trainer.agent
        trainer.optimizer = torch.optim.RMSprop(trainer.agent.parameters(), lr=cfg.train.lr)
    trainer.run_dir.mkdir(parents=True, exist_ok=True)
    for _ in range(warmup):
        trainer.train_step()
    start = time.perf_counter()
    for _ in range(iterations):
        trainer.train_step()
    seconds = time.perf_counter() - start
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return {"agent": agent, "episodes_per_s": iterations * batch / seconds, "seconds": seconds, "peak_rss_mb": peak_mb}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--agents", nargs="*", default=[*AGENTS, "gbe_reference"])
    parser.add_argument("--iterations", type=int, default=10)
    parser.add_argument("--batch", type=int, default=16)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--one", default=None, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.one:
        print(json.dumps(measure(args.one, args.iterations, args.batch, args.threads)))
        return
    torch.manual_seed(0)
    results = {}
    for agent in args.agents:  # one process each: a clean peak RSS
        cmd = [sys.executable, __file__, "--one", agent, "--iterations", str(args.iterations), "--batch", str(args.batch),
               "--threads", str(args.threads)]  # fmt: skip
        out = subprocess.run(cmd, capture_output=True, text=True, check=True).stdout.strip().splitlines()[-1]
        results[agent] = json.loads(out)
        r = results[agent]
        print(f"{agent:18s} {r['episodes_per_s']:8.1f} episodes/s   peak RSS {r['peak_rss_mb']:7.0f} MB", flush=True)
    if "gbe" in results and "gbe_reference" in results:
        ratio = results["gbe"]["episodes_per_s"] / results["gbe_reference"]["episodes_per_s"]
        print(f"GBE batched graph planner vs per-episode reference: {ratio:.2f}x")


if __name__ == "__main__":
    main()
