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

from spo_des.core.constants import CONTACT_ERP, CONTROL_DT_S, PHYSICS_SUBSTEPS, SOLVER_ITERATIONS
from spo_des.core.storage import atomic_write_json, read_table
from spo_des.models.runtime import learned
from spo_des.models.runtime.mlp import save_mlp
from spo_des.models.training.chunk_dagger import ChunkDaggerConfig, train_on_chunks
from spo_des.models.training.dagger import DaggerConfig
from spo_des.models.training.demonstrations import FILE_NAME as DEMONSTRATIONS_FILE
from spo_des.models.training.demonstrations import (
    CollectConfig,
    Demonstrations,
    collect,
    demonstrations_path,
    from_table,
    write_demonstrations,
)
from spo_des.models.training.ensemble import EnsembleConfig, Member, train_members
from spo_des.models.training.evaluation import evaluate
from spo_des.models.training.fit import FitResult, TrainConfig, fit
from spo_des.models.training.model_card import plot_open_loop
from spo_des.models.training.multistep import MultiStepConfig, MultiStepResult, fit_multistep
from spo_des.models.training.recipe import PolicyRun, expert_targets, policy_of, train_policy
from spo_des.robot import World, make_task

log = logging.getLogger(__name__)

CLOSED_LOOP_EPISODES = 20

#: The model card's words for what each policy view reads.
POLICY_INPUTS = {
    "state": "state ++ task.policy_features(state)",
    "egocentric": "task.policy_features(state) ++ heights, orientations, fingers, gripper_cmd",
}
#: The model card's words for what each policy head is trained on.
POLICY_TARGETS = {
    "joint": "expert label (clean action)",
    "cartesian": "expert's Cartesian command at the state: asinh(twist / TWIST_SCALE), gripper",
}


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
    control_dt_s: float = CONTROL_DT_S
    physics_substeps: int = PHYSICS_SUBSTEPS
    solver_iterations: int = SOLVER_ITERATIONS
    contact_erp: float = CONTACT_ERP
    jobs: int = 1
    max_ticks: int = CollectConfig.max_ticks
    #: The closed-loop evaluation's step cap: the scenario's ``max_steps`` (the paper's 600).
    evaluation_max_ticks: int = 600
    evaluation_episodes: int = CLOSED_LOOP_EPISODES
    config: TrainConfig = field(default_factory=TrainConfig)
    dagger: DaggerConfig = field(default_factory=DaggerConfig)
    #: What the policy network outputs (``learned.POLICY_HEADS``).
    policy_head: str = "cartesian"
    #: What the policy network reads of the state (``learned.POLICY_VIEWS``).
    policy_view: str = "egocentric"
    #: ``None``: the one-step world model is kept (the ablation's other arm).
    multistep: MultiStepConfig | None = field(default_factory=MultiStepConfig)
    #: The policy's rounds on the world model's predicted states (``rounds = 0``: none).
    chunk: ChunkDaggerConfig = field(default_factory=ChunkDaggerConfig)
    #: World models beside the recipe's own (``members = 1``: none), design.md §3.12.
    ensemble: EnsembleConfig = field(default_factory=EnsembleConfig)

    def collect_config(self) -> CollectConfig:
        """The demonstrations' settings: the request's task, scenes, seed, control and cap."""
        return CollectConfig(
            task=self.task,
            episodes=self.episodes,
            seed=self.seed,
            control_dt_s=self.control_dt_s,
            physics_substeps=self.physics_substeps,
            solver_iterations=self.solver_iterations,
            contact_erp=self.contact_erp,
            max_ticks=self.max_ticks,
        )


@dataclass(frozen=True)
class TaskSizes:
    """A task's defaults for the sizes ``spo-des train`` does not read from its flags.

    The recipe's own sizes (``TrainRequest``'s defaults) fit the single-object tasks,
    whose experts finish in 250–400 ticks. ``TASK_SIZES`` holds a task's departures
    from them; a flag given on the command line (``--episodes``, ``--epochs``,
    ``--round-episodes``) still wins.
    """

    episodes: int = TrainRequest.episodes
    #: The demonstrations' and every DAgger round's tick cap.
    max_ticks: int = TrainRequest.max_ticks
    evaluation_max_ticks: int = TrainRequest.evaluation_max_ticks
    round_episodes: int = DaggerConfig.episodes_per_round
    max_epochs: int = TrainConfig.max_epochs
    chunk_starts: int = ChunkDaggerConfig.starts


#: put_groceries_in_cupboard: the expert needs about 1,600 ticks for seven items (1,518–
#: 1,621 on three seeds), so its episodes run to 2,000 ticks (3,000 in the evaluation,
#: paper_oracle's cap for this task). Each episode is then four to five single-object
#: episodes long and holds seven pick-and-places, so fewer scenes give as many
#: grasps as the other tasks' 60 + 80, and fewer epochs and chunk starts keep the
#: whole training inside the 15-minute budget (docs/learned_models.md).
TASK_SIZES: dict[str, TaskSizes] = {
    "put_groceries_in_cupboard": TaskSizes(
        episodes=24,
        max_ticks=2000,
        evaluation_max_ticks=3000,
        round_episodes=6,
        max_epochs=20,
        chunk_starts=2000,
    ),
}


def task_sizes(task: str) -> TaskSizes:
    """``TASK_SIZES[task]``, or the recipe's defaults."""
    return TASK_SIZES.get(task, TaskSizes())


@dataclass
class WorldModelRun:
    """The one-step fit and, when trained, the unrolled fine-tuning that started from it."""

    one_step: FitResult
    unrolled: MultiStepResult | None

    @property
    def final(self) -> FitResult | MultiStepResult:
        return self.unrolled if self.unrolled is not None else self.one_step


def build_checkpoint(request: TrainRequest, make_bar: BarFactory | None = None) -> Path:
    """Collect (if needed), DAgger the policy, fit the world model, evaluate, rename into place.

    Whatever stops it (an error, Ctrl-C, SIGTERM raised as an exception) removes the
    temporary folder on the way out: an interrupted training leaves nothing behind.
    """
    out = request.out
    tmp = out.parent / f".{out.name}.tmp-{os.getpid()}"
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    try:
        _build_into(tmp, request, make_bar)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    _replace(tmp, out)
    return out


def _build_into(tmp: Path, request: TrainRequest, make_bar: BarFactory | None) -> None:
    """Every file of the checkpoint, written into ``tmp``."""
    source = request.data if request.data is not None else _collect_into(tmp, request, make_bar)
    demo_table = read_table(demonstrations_path(source))
    demos = from_table(demo_table)
    if demos.task != request.task:
        raise ValueError(f"{source} holds {demos.task!r} demonstrations, not {request.task!r}")
    config = replace(request.config, seed=request.seed)
    task = make_task(request.task)
    world = World(
        task,
        control_dt_s=request.control_dt_s,
        physics_substeps=request.physics_substeps,
        solver_iterations=request.solver_iterations,
        contact_erp=request.contact_erp,
    )
    try:
        calibration = learned.calibration_from_states(
            demos.state, task.variance_floor_vector(), task.state_names()
        )
        policy_run = _train_policy(request, demo_table, world, config, make_bar)
        data = from_table(policy_run.table)
        write_demonstrations(tmp, policy_run.table)
        worlds = _train_world_model(request, data, policy_run.validation, calibration, make_bar)
        policy_run = _train_on_chunks(request, policy_run, data, worlds, world, make_bar)
        members = _train_members(request, data, policy_run.validation, calibration, make_bar)
        save_mlp(policy_run.fit.model, tmp / learned.POLICY_FILE)
        save_mlp(worlds.final.model, tmp / learned.WORLD_MODEL_FILE)
        atomic_write_json(tmp / learned.CALIBRATION_FILE, calibration.to_json())
        evaluation = evaluate(
            request,
            world,
            data,
            policy_run,
            worlds,
            calibration.weights,
            make_bar,
            members,
            tmp,
        )
    finally:
        world.close()
        task.close()
    plot_open_loop(
        evaluation["open_loop"], tmp / learned.FIGURE_FILE, f"{request.task}: learned models"
    )
    card = _card(request, data, source, config, policy_run, worlds, evaluation)
    atomic_write_json(tmp / learned.CARD_FILE, card)


def _train_policy(
    request: TrainRequest,
    demo_table: Any,
    world: World,
    config: TrainConfig,
    make_bar: BarFactory | None,
) -> PolicyRun:
    dagger = request.dagger
    bar = make_bar("train policy (DAgger)", 2 * dagger.rounds + 2, "step") if make_bar else None
    collect = request.collect_config()
    run = train_policy(
        demo_table, world, collect, dagger, config, bar.update if bar else None,
        request.policy_head, request.policy_view,
    )  # fmt: skip
    if bar:
        bar.close()
    return run


def _train_world_model(
    request: TrainRequest,
    data: Demonstrations,
    validation: np.ndarray,
    calibration: learned.StoredCalibration,
    make_bar: BarFactory | None,
) -> WorldModelRun:
    config = replace(request.config, seed=request.seed)
    inputs = np.concatenate([data.state, data.action], axis=1)
    one_step = _fit("world model", inputs, data.next_state - data.state, ~validation,
                    validation, config, make_bar)  # fmt: skip
    if request.multistep is None:
        return WorldModelRun(one_step, None)
    # ``max_epochs`` caps every fit of the run, the unrolled one included.
    epochs = min(request.multistep.max_epochs, config.max_epochs)
    multistep_config = replace(request.multistep, seed=request.seed, max_epochs=epochs)
    bar = (
        make_bar("world model (unrolled)", multistep_config.max_epochs, "epoch")
        if make_bar
        else None
    )

    def on_epoch(epoch: int, train_loss: float, validation_loss: float) -> None:
        log.info(
            "unrolled epoch %d: train %.4f validation %.4f", epoch, train_loss, validation_loss
        )
        if bar:
            bar.update(1)

    unrolled = fit_multistep(one_step.model, data, ~validation, validation, calibration.weights,
                             multistep_config, on_epoch)  # fmt: skip
    if bar:
        bar.close()
    return WorldModelRun(one_step, unrolled)


def _train_on_chunks(
    request: TrainRequest,
    policy_run: PolicyRun,
    data: Demonstrations,
    worlds: WorldModelRun,
    world: World,
    make_bar: BarFactory | None,
) -> PolicyRun:
    """The DAgger policy, fine-tuned on the final world model's predicted chunk states."""
    # ``max_epochs`` caps every fit of the run, the chunk rounds' included.
    chunk = replace(request.chunk, epochs=min(request.chunk.epochs, request.config.max_epochs))
    if chunk.rounds == 0:
        return policy_run
    task, head, view = world.task, request.policy_head, request.policy_view
    bar = make_bar("train policy (chunks)", chunk.rounds, "round") if make_bar else None
    run = train_on_chunks(
        policy_run.fit,
        learned.LearnedWorldModel(worlds.final.model),
        learned.PolicyView(task, view),
        lambda model: policy_of(model, task, head, view),
        lambda states: expert_targets(task, head, states),
        data,
        policy_run.targets,
        policy_run.validation,
        chunk,
        replace(request.config, seed=request.seed),
        bar.update if bar else None,
    )
    if bar:
        bar.close()
    return replace(policy_run, fit=run.fit, chunk_rounds=run.rounds)


def _train_members(
    request: TrainRequest,
    data: Demonstrations,
    validation: np.ndarray,
    calibration: learned.StoredCalibration,
    make_bar: BarFactory | None,
) -> list[Member]:
    """The ensemble's members beside the recipe's world model (none for one member)."""
    count = request.ensemble.members - 1
    if count <= 0:
        return []
    bar = make_bar("world model ensemble", count, "member") if make_bar else None
    members = train_members(
        data, validation, calibration.weights, replace(request.config, seed=request.seed),
        request.multistep, request.ensemble, bar.update if bar else None, request.jobs,
    )  # fmt: skip
    if bar:
        bar.close()
    return members


def _collect_into(folder: Path, request: TrainRequest, make_bar: BarFactory | None) -> Path:
    config = request.collect_config()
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
    data: Demonstrations,
    source: Path,
    config: TrainConfig,
    policy_run: PolicyRun,
    worlds: WorldModelRun,
    evaluation: dict[str, Any],
) -> dict[str, Any]:
    """The model card: data, recipe, both fits and what the evaluation measured."""
    import torch

    held_out = sorted(int(e) for e in np.unique(data.episode[policy_run.validation]))
    world_summary = _fit_summary(worlds.one_step, "state ++ executed action", "next_state - state")
    if worlds.unrolled is not None:
        world_summary["unrolled"] = _unrolled_summary(worlds.unrolled, request.multistep)
    return {
        "task": request.task,
        "state_names": list(data.state_names),
        "data": {
            "path": DEMONSTRATIONS_FILE,
            "source": str(source.resolve()) if request.data is not None else "collected",
            "rows": data.rows,
            "episodes": data.episode_count,
            "rows_per_round": np.bincount(data.round).tolist(),
            "hold_rows": int(data.hold.sum()),
            "validation_episodes": held_out,
            "control_dt_s": data.config["control_dt_s"],
            "physics_substeps": data.config["physics_substeps"],
            "collect": data.config,
        },
        "training": {**asdict(config), "torch": torch.__version__,
                     "torch_threads": 1, "python": platform.python_version()},
        "dagger": {**asdict(request.dagger), "rounds": policy_run.rounds},
        "chunk_dagger": {**asdict(request.chunk), "per_round": policy_run.chunk_rounds},
        "policy": {
            **_fit_summary(policy_run.fit, POLICY_INPUTS[request.policy_view],
                           POLICY_TARGETS[request.policy_head]),
            "head": request.policy_head,
            "view": request.policy_view,
        },
        "world_model": world_summary,
        **evaluation,
        "calibration": learned.CALIBRATION_FILE,
        "figure": learned.FIGURE_FILE,
    }  # fmt: skip


def _unrolled_summary(result: MultiStepResult, config: MultiStepConfig | None) -> dict[str, Any]:
    return {
        **(asdict(config) if config else {}),
        "loss": "mean over k of log(1 + e_k^2), e_k the tube-weighted error, unrolled",
        "initial_validation_loss": result.initial_validation_loss,
        "train_loss": result.train_loss,
        "validation_loss": result.validation_loss,
        "best_epoch": result.best_epoch,
    }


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


def _replace(tmp: Path, out: Path) -> None:
    """Move the finished folder into place; an older checkpoint there is removed after."""
    old = out.parent / f".{out.name}.old-{os.getpid()}"
    if out.exists():
        out.rename(old)
    tmp.rename(out)
    shutil.rmtree(old, ignore_errors=True)
