"""What could an agent recognise where stopping succeeds? The target's category in the view features, per kind of node.

For every item of a split (a diagnostic: it reads the targets, which no agent does): the share of nodes whose
panorama has the target's category channel on, and the mean of the largest box area there, for three kinds of
node: the target viewpoints, the other nodes where stopping succeeds (within 3 m of a goal), and the rest of the
house. Also the items whose category is no channel (no training house has it: the features cannot show it), and
how often an instruction's best word match among the category names (the graph transformer's name relevance) is
the target's category.

    .venv/bin/python benchmarks/target_visibility.py RUN_DIR [--split val_unseen_house] [--out visibility.json]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from soonav.agents.text import instruction_text
from soonav.data.benchmark import Benchmark
from soonav.datasets.episode import Episode
from soonav.evaluation.metrics import SUCCESS_DISTANCE
from soonav.features.objects import normalise_name
from soonav.io import write_json
from soonav.training.run import Run

KINDS = ("target viewpoints", "other success nodes", "rest of the house")


def visibility(bench: Benchmark, features, split: str) -> dict:
    """Per kind of node, the mean over items of the share of nodes showing the target's category and of the
    largest box area there (fraction of the image); the items whose category is no channel."""
    words = features.channel_words()
    category = {w: i for i, (block, w) in enumerate(words) if block == "category" and w}
    shares: dict[str, list[float]] = {k: [] for k in KINDS}
    areas: dict[str, list[float]] = {k: [] for k in KINDS}
    house: list[float] = []
    unknown = items = 0
    for item in bench.items(split):
        items += 1
        name = normalise_name(next((t.obj_name for t in item.targets if t.obj_name), ""))
        if name not in category:
            unknown += 1
            continue
        graph = bench.graphs.get(item.scan)
        seen = np.array([features(item.scan, v)[:, category[name]].max() for v in graph.viewpoints])
        targets = {graph.idx(t.viewpoint) for t in item.targets}
        goals = [graph.idx(path[-1]) for path in item.paths]
        near = set(np.flatnonzero(graph.dist[:, goals].min(1) < SUCCESS_DISTANCE).tolist()) - targets
        rest = set(range(len(graph.viewpoints))) - targets - near
        for kind, nodes in zip(KINDS, (targets, near, rest), strict=True):
            if nodes:
                at = seen[sorted(nodes)]
                shares[kind].append(float(np.mean(at > 0)))
                areas[kind].append(float(np.mean(at)))
        house.append(float(np.mean(seen > 0)))
    return {
        "items": items,
        "category_not_a_channel": unknown,
        "kinds": {
            k: {"items": len(shares[k]), "share_seen": float(np.mean(shares[k])), "mean_area": float(np.mean(areas[k]))}
            for k in KINDS
            if shares[k]
        },
        "share_of_house_seeing_it": {"mean": float(np.mean(house)), "median": float(np.median(house))} if house else {},
    }


def word_match_naming(bench: Benchmark, features, split: str, granularity: str = "full") -> dict:
    """How often the category whose name best matches any of the instruction's words (MiniLM) is the target's."""
    from soonav.agents.language import PretrainedText

    words = features.channel_words()
    names = [w for block, w in words if block == "category" and w]
    text = PretrainedText()
    table = text.phrases(names)
    first: dict[str, Episode] = {}  # one episode per instruction (its starts share it)
    for ep in bench.episodes(split):
        first.setdefault(ep.instruction, ep)
    target = [normalise_name(next((t.obj_name for t in ep.targets if t.obj_name), "")) for ep in first.values()]
    best = text.matches([instruction_text(ep, granularity) for ep in first.values()], table).argmax(1)
    right = np.array([names[b] == name for b, name in zip(best, target, strict=True)])
    channels = set(names)
    known = np.array([name in channels for name in target])
    return {"instructions": len(first), "right": float(right.mean()), "right_known": float(right[known].mean())}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run", type=Path, help="a run folder (its benchmark and features)")
    parser.add_argument("--split", default="val_unseen_house")
    parser.add_argument("--no-words", action="store_true", help="skip the word-match naming (needs MiniLM)")
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args()
    run = Run.open(args.run)
    bench = run.benchmark()
    features = run.features(bench)
    out = {"split": args.split, "visibility": visibility(bench, features, args.split)}
    v = out["visibility"]
    print(f"{args.split}: {v['items']} items, {v['category_not_a_channel']} whose category is no channel")
    for kind, row in v["kinds"].items():
        print(f"  {kind:20s} category in view at {100 * row['share_seen']:5.1f}% of nodes, mean largest box area "
              f"{row['mean_area']:.3f}  ({row['items']} items)")  # fmt: skip
    if v["share_of_house_seeing_it"]:
        print(f"  nodes of the house seeing the category: mean {100 * v['share_of_house_seeing_it']['mean']:.1f}%")
    if not args.no_words:
        out["word_match_naming"] = w = word_match_naming(bench, features, args.split, run.config.agent.granularity)
        print(f"  best word match names the target's category for {100 * w['right']:.1f}% of {w['instructions']} "
              f"instructions ({100 * w['right_known']:.1f}% of those whose category is a channel)")  # fmt: skip
    if args.out:
        write_json(args.out, out, indent=1)
        print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
