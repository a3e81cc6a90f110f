"""``spo-des collect`` and ``spo-des train``, and training on demand for a scenario.

Progress bars (tqdm) go to stderr; the library modules only call the hooks given.
"""

from __future__ import annotations

import argparse
import logging
import os
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING

from spo_des.models.runtime.learned import is_complete
from spo_des.models.training.chunk_dagger import ChunkDaggerConfig
from spo_des.models.training.dagger import DaggerConfig
from spo_des.models.training.demonstrations import CollectConfig, write_demonstrations
from spo_des.models.training.demonstrations import collect as collect_table
from spo_des.models.training.fit import TrainConfig
from spo_des.models.training.pipeline import (
    Bar,
    TaskSizes,
    TrainRequest,
    build_checkpoint,
    task_sizes,
)

if TYPE_CHECKING:
    from spo_des.scenario.scenario import Scenario

log = logging.getLogger(__name__)

CHECKPOINT_ROOT = Path("checkpoints")


def _bar(description: str, total: int, unit: str) -> Bar:
    from tqdm import tqdm

    bar: Bar = tqdm(total=total, desc=description, unit=unit, file=sys.stderr, dynamic_ncols=True)
    return bar


#: Below this many episodes per worker, starting worker processes (~5 s each, spawn
#: re-imports PyBullet and torch) costs more than it saves.
EPISODES_PER_WORKER = 8


def _jobs(requested: int | None, episodes: int) -> int:
    if requested is not None:
        return requested
    return max(1, min(os.cpu_count() or 1, episodes // EPISODES_PER_WORKER))


def collect(args: argparse.Namespace) -> int:
    """``spo-des collect --task T --episodes N --out DIR [--seed S] [--jobs J]``."""
    config = CollectConfig(
        task=args.task,
        episodes=args.episodes,
        seed=args.seed,
        max_ticks=task_sizes(args.task).max_ticks,
    )
    bar = _bar("collect", args.episodes, "episode")
    table = collect_table(config, jobs=_jobs(args.jobs, args.episodes), progress=bar.update)
    bar.close()
    path = write_demonstrations(args.out, table)
    print(f"demonstrations: {path} ({table.num_rows} transitions, {args.episodes} episodes)")
    return 0


def train(args: argparse.Namespace) -> int:
    """``spo-des train --task T [--data DIR] [--out DIR] [--seed S] [--episodes N]``
    ``[--epochs E]``; without ``--data`` the demonstrations are collected first."""
    sizes = task_sizes(args.task)
    epochs = args.epochs if args.epochs is not None else sizes.max_epochs
    config = replace(TrainConfig(), max_epochs=epochs)
    episodes = args.episodes if args.episodes is not None else sizes.episodes
    if args.chunk_rounds < 0:
        message = f"error: --chunk-rounds: expected 0 or more, got {args.chunk_rounds}"
        print(message, file=sys.stderr)
        raise SystemExit(2)
    request = TrainRequest(
        task=args.task,
        out=args.out if args.out is not None else CHECKPOINT_ROOT / args.task,
        data=args.data,
        episodes=episodes,
        seed=args.seed,
        jobs=_jobs(None, episodes),
        max_ticks=sizes.max_ticks,
        evaluation_max_ticks=sizes.evaluation_max_ticks,
        config=config,
        dagger=_dagger(args, sizes),
        policy_head=args.policy_head,
        policy_view=args.policy_view,
        chunk=replace(ChunkDaggerConfig(), rounds=args.chunk_rounds, starts=sizes.chunk_starts),
    )
    if args.one_step:
        request = replace(request, multistep=None)
    started = time.perf_counter()  # host clock for the message only
    folder = build_checkpoint(request, _bar)
    print(f"checkpoint: {folder} ({time.perf_counter() - started:.0f} s)")
    print(f"model card: {folder / 'model_card.json'}")
    return 0


def _dagger(args: argparse.Namespace, sizes: TaskSizes) -> DaggerConfig:
    """The DAgger schedule from ``--betas`` and ``--round-episodes`` (the task's otherwise)."""
    config = replace(DaggerConfig(), episodes_per_round=sizes.round_episodes)
    if args.betas is not None:
        text = args.betas.strip()
        betas = tuple(float(b) for b in text.split(",")) if text else ()
        if any(not 0.0 <= b <= 1.0 for b in betas):
            message = f"error: --betas: each share must be in [0, 1], got {args.betas!r}"
            print(message, file=sys.stderr)
            raise SystemExit(2)
        config = replace(config, betas=betas)
    if args.round_episodes is not None:
        config = replace(config, episodes_per_round=args.round_episodes)
    return config


def ensure_checkpoint(scenario: Scenario) -> None:
    """Train the scenario's learned checkpoint if it is missing and the scenario says how."""
    model = scenario.model
    assert model.checkpoint is not None  # a learned model's: the scenario reader requires it
    if is_complete(model.checkpoint):
        return
    spec = model.train
    if spec is None:
        raise FileNotFoundError(f"{model.checkpoint} is not a trained checkpoint")
    control = scenario.control
    request = TrainRequest(
        task=scenario.task,
        out=Path(model.checkpoint),
        episodes=spec.episodes,
        seed=spec.seed,
        control_dt_s=1.0 / control.rate_hz,
        physics_substeps=control.physics_substeps,
        jobs=_jobs(None, spec.episodes),
        # The scenario's train: section has no tick cap: the task's own (TASK_SIZES).
        max_ticks=task_sizes(scenario.task).max_ticks,
        config=replace(TrainConfig(), max_epochs=spec.max_epochs),
        evaluation_episodes=spec.evaluation_episodes,
        evaluation_max_ticks=control.max_steps,
        dagger=replace(DaggerConfig(), betas=spec.betas, episodes_per_round=spec.round_episodes),
        policy_head=spec.policy_head,
        policy_view=spec.policy_view,
        chunk=replace(
            ChunkDaggerConfig(),
            rounds=spec.chunk_rounds,
            starts=task_sizes(scenario.task).chunk_starts,
        ),
    )
    if not spec.unrolled:
        request = replace(request, multistep=None)
    log.warning("training %s for %s (no checkpoint yet)", model.checkpoint, scenario.task)
    build_checkpoint(request, _bar)
