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

from spo_des.core.progress import make_bar
from spo_des.models.runtime.learned import is_complete
from spo_des.models.training.chunk_dagger import ChunkDaggerConfig
from spo_des.models.training.dagger import DaggerConfig
from spo_des.models.training.demonstrations import CollectConfig, write_demonstrations
from spo_des.models.training.demonstrations import collect as collect_table
from spo_des.models.training.ensemble import EnsembleConfig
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
    bar: Bar = make_bar(description, total, unit)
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
    for flag, value, least in (("--chunk-rounds", args.chunk_rounds, 0),
                               ("--ensemble", args.ensemble, 1)):  # fmt: skip
        if value < least:
            print(f"error: {flag}: expected {least} or more, got {value}", file=sys.stderr)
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
        ensemble=EnsembleConfig(members=args.ensemble),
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


#: The recipe as measured (docs/learned_models.md): ``spo-des train``'s defaults on
#: insert_onto_square_peg took 7 min 21 s to 7 min 56 s wall on the quiet 2-core machine.
RECIPE_MINUTES = 8.0
#: Of the recipe's time, the share of simulated episodes (collection, the DAgger rounds,
#: the evaluation) as against the network fits.
_EPISODE_SHARE = 0.55


def _work(request: TrainRequest) -> tuple[float, float]:
    """(simulated ticks at most, epochs at most) of a training request."""
    rounds = len(request.dagger.betas)
    episodes = (
        request.episodes
        + rounds * request.dagger.episodes_per_round
        + 2 * request.evaluation_episodes
    )
    fits = request.config.max_epochs * (2 + rounds + request.chunk.rounds)
    return float(episodes * request.max_ticks), float(fits)


def training_minutes(request: TrainRequest) -> float:
    """A rough wall time of ``request`` on 2 quiet cores: the measured recipe scaled by
    its simulated ticks and its epochs (a busy machine takes 2-3 times as long)."""
    ticks, fits = _work(request)
    recipe_ticks, recipe_fits = _work(TrainRequest(task="insert_onto_square_peg", out=Path()))
    share = _EPISODE_SHARE * ticks / recipe_ticks + (1 - _EPISODE_SHARE) * fits / recipe_fits
    return RECIPE_MINUTES * share


def training_notes(scenario: Scenario) -> list[str]:
    """One line per checkpoint the scenario will train before its episodes run (a learned
    model with ``train:`` whose checkpoint does not exist yet), with a rough duration."""
    notes: dict[str, str] = {}
    for point in scenario.points():
        model, checkpoint = point.scenario.model, point.scenario.model.checkpoint
        if model.kind != "learned" or model.train is None or checkpoint is None:
            continue
        if checkpoint in notes or is_complete(checkpoint):
            continue
        minutes = training_minutes(_request(point.scenario))
        took = "under a minute" if minutes < 1 else f"roughly {minutes:.0f} minutes"
        notes[checkpoint] = (
            f"the checkpoint {os.path.normpath(checkpoint)} does not exist yet: it will"
            f" be trained first, as model.train says ({took} on 2 cores, 2-3 times that on"
            " a busy machine)"
        )
    return list(notes.values())


def ensure_checkpoint(scenario: Scenario) -> None:
    """Train the scenario's learned checkpoint if it is missing and the scenario says how."""
    model = scenario.model
    assert model.checkpoint is not None  # a learned model's: the scenario reader requires it
    if is_complete(model.checkpoint):
        return
    if model.train is None:
        raise FileNotFoundError(f"{model.checkpoint} is not a trained checkpoint")
    log.info("training %s for %s (no checkpoint yet)", model.checkpoint, scenario.task)
    build_checkpoint(_request(scenario), _bar)


def _request(scenario: Scenario) -> TrainRequest:
    """The training a scenario's ``model.train`` section asks for."""
    model, spec, control = scenario.model, scenario.model.train, scenario.control
    assert spec is not None and model.checkpoint is not None  # callers check both
    request = TrainRequest(
        task=scenario.task,
        out=Path(model.checkpoint),
        episodes=spec.episodes,
        seed=spec.seed,
        control_dt_s=1.0 / control.rate_hz,
        physics_substeps=scenario.physics.substeps,
        solver_iterations=scenario.physics.solver_iterations,
        contact_erp=scenario.physics.contact_erp,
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
        ensemble=EnsembleConfig(members=spec.ensemble),
    )
    return request if spec.unrolled else replace(request, multistep=None)
