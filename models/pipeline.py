"""Demonstrations in, a complete checkpoint folder out (``spo-des train``, ``prepare_models``).

The folder is assembled under a temporary sibling name and renamed at the end, so an
interrupted training leaves either the old checkpoint or none, never half of one.
"""

from __future__ import annotations

import logging
import os
import platform
import shutil
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from spo_des.models import learned
from spo_des.models.demonstrations import (
    CollectConfig,
    Demonstrations,
    collect,
    read_demonstrations,
    write_demonstrations,
)
from spo_des.models.mlp import save_mlp
from spo_des.models.model_card import closed_loop_success, open_loop_error, plot_open_loop
from spo_des.models.training import FitResult, TrainConfig, fit, split_by_episode
from spo_des.robot import World, make_task
from spo_des.storage import atomic_write_json

log = logging.getLogger(__name__)

OPEN_LOOP_STARTS = 64
CLOSED_LOOP_EPISODES = 4


class Bar(Protocol):
    def update(self, n: float = 1) -> Any: ...
    def close(self) -> None: ...


#: ``make_bar(description, total, unit)``: a progress bar, or ``None`` for silence.
BarFactory = Callable[[str, int, str], Bar]


@dataclass(frozen=True)
class TrainRequest:
    """One ``train`` run; without ``data`` the demonstrations are collected first."""

    task: str
    out: Path
    data: Path | None = None
    episodes: int = 60
    seed: int = 0
    control_dt_s: float = 0.02
    physics_substeps: int = 5
    jobs: int = 1
    max_ticks: int = CollectConfig.max_ticks
    evaluation_episodes: int = CLOSED_LOOP_EPISODES
    config: TrainConfig = field(default_factory=TrainConfig)


def build_checkpoint(request: TrainRequest, make_bar: BarFactory | None = None) -> Path:
    """Collect (if needed), train both models, calibrate, evaluate, write, rename into place."""
    out = request.out
    tmp = out.parent / f".{out.name}.tmp-{os.getpid()}"
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    data_path = request.data if request.data is not None else _collect_into(tmp, request, make_bar)
    demos = read_demonstrations(data_path)
    if demos.task != request.task:
        raise ValueError(f"{data_path} holds {demos.task!r} demonstrations, not {request.task!r}")
    config = replace(request.config, seed=request.seed)
    train, validation = split_by_episode(demos.episode, config.validation_fraction, config.seed)
    policy_fit = _fit("policy", demos.state, demos.label, train, validation, config, make_bar)
    model_inputs = np.concatenate([demos.state, demos.action], axis=1)
    world_fit = _fit(
        "world model", model_inputs, demos.next_state - demos.state, train, validation, config,
        make_bar,
    )  # fmt: skip
    save_mlp(policy_fit.model, tmp / learned.POLICY_FILE)
    save_mlp(world_fit.model, tmp / learned.WORLD_MODEL_FILE)
    card = _card(request, demos, data_path, config, validation, policy_fit, world_fit, tmp)
    atomic_write_json(tmp / learned.CARD_FILE, card)
    _replace(tmp, out)
    return out


def _collect_into(folder: Path, request: TrainRequest, make_bar: BarFactory | None) -> Path:
    config = CollectConfig(
        task=request.task,
        episodes=request.episodes,
        seed=request.seed,
        control_dt_s=request.control_dt_s,
        physics_substeps=request.physics_substeps,
        max_ticks=request.max_ticks,
    )
    bar = make_bar("collect", request.episodes, "episode") if make_bar else None
    table = collect(config, jobs=request.jobs, progress=bar.update if bar else None)
    if bar:
        bar.close()
    return write_demonstrations(folder, table)


def _fit(
    name: str,
    inputs: np.ndarray,
    targets: np.ndarray,
    train: np.ndarray,
    validation: np.ndarray,
    config: TrainConfig,
    make_bar: BarFactory | None,
) -> FitResult:
    bar = make_bar(f"train {name}", config.max_epochs, "epoch") if make_bar else None

    def on_epoch(epoch: int, train_loss: float, validation_loss: float) -> None:
        log.info(
            "%s epoch %d: train %.5f validation %.5f", name, epoch, train_loss, validation_loss
        )
        if bar:
            bar.update(1)

    result = fit(inputs, targets, train, validation, config, on_epoch)
    if bar:
        bar.close()
    return result


def _card(
    request: TrainRequest,
    demos: Demonstrations,
    data_path: Path,
    config: TrainConfig,
    validation: np.ndarray,
    policy_fit: FitResult,
    world_fit: FitResult,
    folder: Path,
) -> dict[str, Any]:
    """Calibration and evaluation written into ``folder``; the card's contents returned."""
    import torch

    task = make_task(request.task)
    calibration = learned.calibration_from_states(
        demos.state, task.variance_floor_vector(), task.state_names()
    )
    atomic_write_json(folder / learned.CALIBRATION_FILE, calibration.to_json())
    evaluation = _evaluate(request, demos, validation, policy_fit, world_fit, calibration.weights)
    plot_open_loop(
        evaluation["open_loop"], folder / learned.FIGURE_FILE, f"{request.task}: learned models"
    )
    task.close()
    held_out = sorted(int(e) for e in np.unique(demos.episode[validation]))
    return {
        "task": request.task,
        "state_names": list(demos.state_names),
        "data": {
            "path": str(data_path.resolve()) if request.data is not None else data_path.name,
            "rows": demos.rows,
            "episodes": demos.episode_count,
            "hold_rows": int(demos.hold.sum()),
            "validation_episodes": held_out,
            "control_dt_s": demos.config["control_dt_s"],
            "physics_substeps": demos.config["physics_substeps"],
            "collect": demos.config,
        },
        "training": {**asdict(config), "torch": torch.__version__,
                     "torch_threads": 1, "python": platform.python_version()},
        "policy": _fit_summary(policy_fit, "state", "expert label (clean action)"),
        "world_model": _fit_summary(world_fit, "state ++ executed action", "next_state - state"),
        **evaluation,
        "calibration": learned.CALIBRATION_FILE,
        "figure": learned.FIGURE_FILE,
    }  # fmt: skip


def _fit_summary(result: FitResult, inputs: str, targets: str) -> dict[str, Any]:
    spec = result.model.spec
    return {
        "inputs": inputs,
        "targets": targets,
        "sizes": [spec.inputs, *[spec.hidden_units] * spec.hidden_layers, spec.outputs],
        "parameters": int(sum(p.numel() for p in result.model.net.parameters())),
        "epochs": result.epochs,
        "best_epoch": result.best_epoch,
        "train_loss": result.train_loss,
        "validation_loss": result.validation_loss,
        "best_validation_loss": result.best_validation_loss,
    }


def _evaluate(
    request: TrainRequest,
    demos: Demonstrations,
    validation: np.ndarray,
    policy_fit: FitResult,
    world_fit: FitResult,
    weights: np.ndarray,
) -> dict[str, Any]:
    """Open-loop error from held-out start states; the policy's closed-loop success."""
    policy = learned.LearnedPolicy(policy_fit.model)
    world_model = learned.LearnedWorldModel(world_fit.model)
    candidates = np.flatnonzero(validation & ~demos.hold)
    rng = np.random.Generator(np.random.PCG64(request.seed))
    chosen = np.sort(rng.choice(candidates, min(OPEN_LOOP_STARTS, candidates.size), replace=False))
    task = make_task(request.task)
    world = World(
        task, control_dt_s=request.control_dt_s, physics_substeps=request.physics_substeps
    )
    try:
        error = open_loop_error(
            policy, world_model, world, demos.state[chosen], weights, task.epsilon_default
        )
        max_ticks = int(demos.config["max_ticks"])
        closed = closed_loop_success(
            policy,
            world,
            episodes=request.evaluation_episodes,
            seed=request.seed + 1,
            max_ticks=max_ticks,
        )
    finally:
        world.close()
        task.close()
    return {"open_loop": error, "closed_loop": closed}


def _replace(tmp: Path, out: Path) -> None:
    """Move the finished folder into place; an older checkpoint there is removed after."""
    old = out.parent / f".{out.name}.old-{os.getpid()}"
    if out.exists():
        out.rename(old)
    tmp.rename(out)
    shutil.rmtree(old, ignore_errors=True)
