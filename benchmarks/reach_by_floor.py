"""Does the search fail a floor away? Reached targets by the target's level against the start's, from saved runs.

A diagnostic over finished runs' predictions (``RUN/predictions/SPLIT.json``): it reads the targets, which no agent
does. Each episode is put on the start's floor or on another one (the mean height of the target's viewpoints more
than ``--level-metres`` above or below the start viewpoint), and for each run it prints the share of episodes whose
path visits a target viewpoint ("reached") and that end on one, with the median shortest path from the start.

    .venv/bin/python benchmarks/reach_by_floor.py RUN_DIR [RUN_DIR ...] [--split val_unseen_house]
        [--level-metres 1.5] [--out reach-by-floor.json]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from soonav.errors import DataError
from soonav.io import write_json
from soonav.training.run import Run


def episode_rows(run_dir: Path, split: str, level_metres: float) -> np.ndarray:
    """Per saved trajectory of ``run_dir``'s ``split``: [another floor, reached, ended on a target, shortest m]."""
    run = Run.open(run_dir)
    bench = run.benchmark()
    items = {str(it.instr_id): it for it in bench.items(split)}
    path = run_dir / "predictions" / f"{split}.json"
    if not path.exists():
        raise DataError("no saved predictions (a finished run writes them)", file=str(path))
    rows = []
    for entry in json.loads(path.read_text()):
        item = items.get(str(entry["instr_id"]))
        if item is None:
            raise DataError(f"instr_id {entry['instr_id']} is not in {split}", file=str(path), field="instr_id")
        graph = bench.graphs[item.scan]
        targets = np.array(sorted(graph.idx(v) for v in item.target_viewpoints if v in graph))
        for trajectory in entry["trajectory"]:
            visited = [graph.idx(step[0]) for step in trajectory["path"]]
            start, end = visited[0], visited[-1]
            rise = graph.positions[targets, 2].mean() - graph.positions[start, 2]
            rows.append((
                abs(rise) > level_metres, bool(np.isin(visited, targets).any()), end in targets,
                graph.dist[start, targets].min(),
            ))  # fmt: skip
    return np.array(rows, dtype=np.float64)


def summary(rows: np.ndarray) -> dict[str, dict[str, float]]:
    """Episodes, reached and ended-on-target shares (%) and the median shortest metres, per floor group."""
    out = {}
    for name, mask in (
        ("start's floor", rows[:, 0] == 0),
        ("another floor", rows[:, 0] == 1),
        ("all", rows[:, 0] >= 0),
    ):
        part = rows[mask]
        out[name] = {
            "episodes": int(mask.sum()),
            "reached": 100.0 * float(part[:, 1].mean()) if len(part) else float("nan"),
            "ended_on_target": 100.0 * float(part[:, 2].mean()) if len(part) else float("nan"),
            "median_shortest_m": float(np.median(part[:, 3])) if len(part) else float("nan"),
        }
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", type=Path)
    parser.add_argument("--split", default="val_unseen_house")
    parser.add_argument("--level-metres", type=float, default=1.5)
    parser.add_argument("--out", type=Path)
    args = parser.parse_args()
    results = {}
    for run_dir in args.runs:
        results[run_dir.name] = groups = summary(episode_rows(run_dir, args.split, args.level_metres))
        print(run_dir.name)
        for name, g in groups.items():
            print(f"  {name:14s} {g['episodes']:5d} episodes  reached {g['reached']:5.1f}%  ended on a target "
                  f"{g['ended_on_target']:5.1f}%  shortest {g['median_shortest_m']:.1f} m (median)")  # fmt: skip
    if args.out:
        write_json(args.out, {"split": args.split, "level_metres": args.level_metres, "runs": results})


if __name__ == "__main__":
    main()
