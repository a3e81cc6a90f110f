"""``make bench`` part (h): the join and the report of a large run folder, in memory.

A synthetic run folder is written with the real schemas (``results.EPISODE_SCHEMA``,
``TICK_SCHEMA``): ``--episodes`` parts of ``--ticks`` ticks each, over ``--points``
sweep points and five strategies (none of kind ``spo``, so the report also makes its
pass over the whole trace to choose the timeline's strategy). The tick values are drawn
from a seeded generator, so the parts compress as a run's would rather than as
constants. Then, each in its own child process, the streamed join
(``runner.join_parts``) and the full report (``analysis.write_report``) run, and the
child's peak resident memory and wall time are printed. ``--reference`` adds what the
code before issue 15 item 5 held: all parts concatenated in memory, and the whole
``ticks.parquet`` loaded as a frame (``load``). The folder is deleted afterwards unless
``--keep``.

``make bench`` runs it at 500 episodes × 3,000 ticks (1.5 M tick rows, two row
groups); the issue's size is
``python -m spo_des.tools.bench_results --episodes 20000 --ticks 3000`` (60 M tick rows,
about 1.5 GB of disk for parts and results, docs/performance.md).
"""

from __future__ import annotations

import argparse
import json
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from spo_des.core.results import EPISODE_SCHEMA, TICK_SCHEMA
from spo_des.core.storage import PARQUET_OPTIONS
from spo_des.study.episode import EpisodeKey
from spo_des.study.run_folder import RunFolder

EPISODES = 500
TICKS = 3_000
POINTS = 20
STRATEGIES = ["blocking", "t1sc", "nftc", "open_loop_chunk", "spo_pipelined"]
TARGETS_MB = {"join": 1024.0, "report": 2048.0}
COMPONENTS = ["", "ee_x", "ee_y", "ee_z", "obj_x", "q3"]


@dataclass(frozen=True)
class Planned:
    """A synthetic folder's episode: only its key (what the join reads)."""

    key: EpisodeKey


def plan(episodes: int, points: int) -> list[Planned]:
    """The folder's episodes in key order: points × strategies × replicates."""
    replicates = max(1, episodes // (points * len(STRATEGIES)))
    return [
        Planned(EpisodeKey(p, f"rtt_ms={20 * (p + 1)}", s, s, r))
        for p in range(points)
        for s in STRATEGIES
        for r in range(replicates)
    ]


def episode_row(key: EpisodeKey, ticks: int, rng: np.random.Generator) -> pa.Table:
    row: dict[str, object] = {}
    for field in EPISODE_SCHEMA:
        if pa.types.is_string(field.type):
            row[field.name] = ""
        elif pa.types.is_boolean(field.type):
            row[field.name] = bool(rng.random() < 0.9)
        elif pa.types.is_integer(field.type):
            row[field.name] = int(rng.integers(0, 100))
        else:
            row[field.name] = float(rng.random())
    row |= {
        "scenario": "synthetic",
        "point": key.point,
        "point_label": key.point_label,
        "strategy": key.strategy,
        "strategy_kind": key.kind,
        "replicate": key.replicate,
        "task": "stack_blocks",
        "end_reason": "success",
        "safe_stop": "zero_velocity",
        "ticks": ticks,
        "robot": 0,
        "subgoals_total": 4,
        "subgoals_done": 4,
        "pushes_applied": 0,  # counts the report checks against each other: none
        "pushes_verified": 0,
        "pushes_detected": 0,
        "detect_ticks_mean": float("nan"),
    }
    return pa.Table.from_pylist([row], schema=EPISODE_SCHEMA)


def tick_part(key: EpisodeKey, ticks: int, rng: np.random.Generator) -> pa.Table:
    checked = rng.random(ticks) < 0.5
    e_t = np.where(checked, rng.gamma(2.0, 0.2, ticks), np.nan)
    miss = checked & (e_t > 1.0)
    columns = {
        "point": np.full(ticks, key.point, np.int32),
        "strategy": pa.array([key.strategy] * ticks, pa.string()),
        "replicate": np.full(ticks, key.replicate, np.int32),
        "tick": np.arange(ticks, dtype=np.int32),
        "t_s": np.arange(ticks) * 0.02,
        "executed": rng.random(ticks) < 0.7,
        "cache_depth": rng.integers(0, 12, ticks).astype(np.int32),
        "horizon_k": rng.integers(1, 16, ticks).astype(np.int32),
        "e_t": e_t,
        "miss": miss,
        "miss_component": pa.array(
            np.where(miss, np.array(COMPONENTS)[rng.integers(1, 6, ticks)], ""), pa.string()
        ),
        "request_sent": rng.random(ticks) < 0.1,
        "replies_delivered": (rng.random(ticks) < 0.1).astype(np.int32),
        "outage": (np.arange(ticks) // 250) % 8 == 7,
        "staleness_ms": rng.gamma(3.0, 20.0, ticks),
        "subgoals_done": (np.arange(ticks) * 4 // ticks).astype(np.int32),
        "robot": np.zeros(ticks, np.int32),
    }
    return pa.table(columns, schema=TICK_SCHEMA)


def write_folder(path: Path, episodes: int, ticks: int, points: int, seed: int = 0) -> int:
    """A run folder of committed parts, a manifest and a scenario; returns the parts."""
    folder = RunFolder(path)
    jobs = plan(episodes, points)
    rng = np.random.default_rng(seed)
    for job in jobs:
        # plain writes, no fsync per part: the folder is scratch, only its size matters
        pq.write_table(
            episode_row(job.key, ticks, rng),
            folder.part_path(job.key.name, "episode"),
            **PARQUET_OPTIONS,
        )
        pq.write_table(
            tick_part(job.key, ticks, rng),
            folder.part_path(job.key.name, "ticks"),
            **PARQUET_OPTIONS,
        )
    manifest = {
        "seed": seed,
        "strategies": [{"label": s, "kind": s} for s in STRATEGIES],
        "points": [{"index": p, "label": f"rtt_ms={20 * (p + 1)}"} for p in range(points)],
    }
    (path / "manifest.json").write_text(json.dumps(manifest))
    (path / "scenario.yaml").write_text("name: synthetic\nreport:\n  baselines: [blocking]\n")
    return len(jobs)


def child(task: str, path: Path, episodes: int, points: int) -> None:
    """Run one measured task in this (fresh) process and print its figures as JSON."""
    start = time.perf_counter()
    if task == "join":
        from spo_des.study.runner import join_parts

        join_parts(RunFolder(path), plan(episodes, points))
    elif task == "report":
        from spo_des.analysis.report import write_report

        write_report(path)
    elif task == "concat":  # the join before: every part in memory, then one write
        jobs = plan(episodes, points)
        parts = [pq.read_table(RunFolder(path).part_path(j.key.name, "ticks")) for j in jobs]
        table = pa.concat_tables(parts).combine_chunks()
        pq.write_table(table, path / "concat.parquet", **PARQUET_OPTIONS)
    elif task == "load":  # what the report loaded before: the whole trace as a frame
        from spo_des.analysis.load import load

        load(path)
    wall_s = time.perf_counter() - start
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # KiB on Linux
    print(json.dumps({"task": task, "wall_s": wall_s, "peak_mb": peak_mb}))


def measure(task: str, path: Path, episodes: int, points: int) -> dict[str, float]:
    words = [str(episodes), str(points)]
    command = [
        sys.executable,
        "-m",
        "spo_des.tools.bench_results",
        "--child",
        task,
        str(path),
        *words,
    ]
    done = subprocess.run(command, capture_output=True, text=True, check=True)
    return dict(json.loads(done.stdout.strip().splitlines()[-1]))


def _mb(path: Path) -> float:
    return sum(f.stat().st_size for f in path.rglob("*") if f.is_file()) / 2**20


def print_results_memory(
    episodes: int = EPISODES,
    ticks: int = TICKS,
    points: int = POINTS,
    reference: bool = False,
    keep: Path | None = None,
) -> None:
    """(h) Write the synthetic folder, then join and report it, each in a child."""
    root = keep or Path(tempfile.mkdtemp(prefix="spo-des-bench-results-"))
    path = root / "run"
    try:
        start = time.perf_counter()
        parts = write_folder(path, episodes, ticks, points)
        made_s = time.perf_counter() - start
        print(
            f"\n(h) join and report of a synthetic run folder: {parts} episodes × {ticks} "
            f"ticks = {parts * ticks / 1e6:.1f} M tick rows, {points} sweep points "
            f"(parts written in {made_s:.0f} s, {_mb(path / 'parts'):.0f} MB)"
        )
        tasks = ["join", "report"] + (["concat", "load"] if reference else [])
        for task in tasks:
            got = measure(task, path, episodes, points)
            target = TARGETS_MB.get(task)
            note = f" (target ≤ {target:.0f} MB)" if target else " (the code before, reference)"
            print(
                f"  {task:<7} peak RSS {got['peak_mb']:7.0f} MB{note}, wall {got['wall_s']:6.1f} s"
            )
        sizes = {
            name: (path / name).stat().st_size / 2**20
            for name in ("episodes.parquet", "ticks.parquet")
        }
        print("  " + ", ".join(f"{name} {mb:.0f} MB" for name, mb in sizes.items()))
        print(f"  disk used by the folder: {_mb(path):.0f} MB")
    finally:
        if keep is None:
            shutil.rmtree(root, ignore_errors=True)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m spo_des.tools.bench_results", description=__doc__
    )
    parser.add_argument("--episodes", type=int, default=EPISODES)
    parser.add_argument("--ticks", type=int, default=TICKS)
    parser.add_argument("--points", type=int, default=POINTS)
    parser.add_argument("--reference", action="store_true", help="also the code before")
    parser.add_argument("--keep", type=Path, default=None, help="write the folder here, keep it")
    parser.add_argument("--child", nargs=4, metavar=("TASK", "FOLDER", "EPISODES", "POINTS"))
    args = parser.parse_args(argv)
    if args.child:
        task, folder, episodes, points = args.child
        child(task, Path(folder), int(episodes), int(points))
        return 0
    print_results_memory(args.episodes, args.ticks, args.points, args.reference, args.keep)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
