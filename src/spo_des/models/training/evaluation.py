"""The model card's measurements of a fresh training run (``pipeline.build_checkpoint``).

Open loop: from start states of held-out episodes (demonstrations and the learner's own
DAgger rollouts), the final policy rolls out through the world model and the true world
executes the same actions blind (``model_card.open_loop_error``). The one-step world
model is measured on the same starts beside the unrolled one: that pair is the card's
world-model ablation. Closed loop: the final policy alone and the behaviour-cloning
policy (round 0) on the same fresh scenes at zero delay: the policy ablation.
"""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from spo_des.models.protocols import Policy
from spo_des.models.runtime import learned
from spo_des.models.runtime.ensemble import EnsembleWorldModel, write_ensemble
from spo_des.models.training import ensemble as ens
from spo_des.models.training.demonstrations import Demonstrations
from spo_des.models.training.model_card import closed_loop_success, open_loop_error
from spo_des.models.training.recipe import PolicyRun, policy_of
from spo_des.robot import World

if TYPE_CHECKING:
    from spo_des.models.training.pipeline import BarFactory, TrainRequest, WorldModelRun

#: Held-out open-loop start states per closed-loop scene: 200 for the card's 20 scenes
#: (a share of 0.9 then has a binomial standard error of 0.02), fewer for a smoke run.
OPEN_LOOP_STARTS_PER_SCENE = 10
#: Closed-loop scenes are seeded apart from the demonstrations' and DAgger's.
CLOSED_LOOP_STREAM = 2000


def open_loop_starts(
    data: Demonstrations, validation: np.ndarray, seed: int, scenes: int
) -> tuple[np.ndarray, np.ndarray]:
    """The card's open-loop start rows (``OPEN_LOOP_STARTS_PER_SCENE`` per closed-loop
    scene, of the held-out rows that are not holds, seeded), and the candidates left."""
    candidates = np.flatnonzero(validation & ~data.hold)
    rng = np.random.Generator(np.random.PCG64(seed))
    count = min(OPEN_LOOP_STARTS_PER_SCENE * scenes, candidates.size)
    chosen = np.sort(rng.choice(candidates, count, replace=False))
    return chosen, np.setdiff1d(candidates, chosen)


def evaluate(
    request: TrainRequest,
    world: World,
    data: Demonstrations,
    policy_run: PolicyRun,
    worlds: WorldModelRun,
    weights: np.ndarray,
    make_bar: BarFactory | None,
    members: list[ens.Member] | None = None,
    folder: Path | None = None,
) -> dict[str, Any]:
    """Open-loop error (final and one-step world model); closed-loop success (final, BC).

    With ``members`` (an ensemble), its spread is calibrated on held-out starts of its
    own, written into ``folder`` and measured on the open-loop starts (``_ensemble``).
    """
    task, head, view = world.task, request.policy_head, request.policy_view
    policy = policy_of(policy_run.fit.model, task, head, view)
    chosen, rest = open_loop_starts(
        data, policy_run.validation, request.seed, request.evaluation_episodes
    )
    starts = data.state[chosen]
    epsilon = world.task.epsilon_default
    out: dict[str, Any] = {
        "open_loop": open_loop_error(
            policy, learned.LearnedWorldModel(worlds.final.model), world, starts, weights, epsilon
        )
    }
    if worlds.unrolled is not None:
        one_step = learned.LearnedWorldModel(worlds.one_step.model)
        out["open_loop_one_step"] = open_loop_error(
            policy, one_step, world, starts, weights, epsilon
        )
    if members:
        assert folder is not None
        out["ensemble"] = _ensemble(
            request, world, data, policy, worlds, members, starts, rest, weights, folder
        )
    episodes = request.evaluation_episodes
    bar = make_bar("evaluate", 2 * episodes, "episode") if make_bar else None
    seed = request.seed * CLOSED_LOOP_STREAM + CLOSED_LOOP_STREAM
    max_ticks = request.evaluation_max_ticks
    for key, model in (
        ("closed_loop", policy_run.fit.model),
        ("closed_loop_bc", policy_run.bc_fit.model),
    ):
        out[key] = closed_loop_success(
            policy_of(model, task, head, view), world, episodes=episodes, seed=seed,
            max_ticks=max_ticks, progress=bar.update if bar else None,
        )  # fmt: skip
    if bar:
        bar.close()
    return out


def _ensemble(
    request: TrainRequest,
    world: World,
    data: Demonstrations,
    policy: Policy,
    worlds: WorldModelRun,
    members: list[ens.Member],
    starts: np.ndarray,
    rest: np.ndarray,
    weights: np.ndarray,
    folder: Path,
) -> dict[str, Any]:
    """Calibrate the spread's scale on starts the measurement does not use; measure."""
    models = [worlds.final.model, *(m.model for m in members)]
    ensemble = EnsembleWorldModel(models)
    count, spread = ens.calibrate_and_measure(
        policy, ensemble, world, data, starts, rest, weights, request.seed
    )
    meta = {"spread_scale": ensemble.scale.tolist(), "calibration_starts": count,
            "config": asdict(request.ensemble)}  # fmt: skip
    write_ensemble(folder, models, meta)
    epsilon = world.task.epsilon_default
    return {
        **asdict(request.ensemble),
        "member_seeds": [request.seed, *(m.seed for m in members)],
        "member_train_scenes": [m.train_scenes for m in members],
        "member_one_step_epochs": [m.one_step_epochs for m in members],
        "member_unrolled_best_epoch": [m.unrolled_best_epoch for m in members],
        "calibration_starts": count,
        "spread": spread,
        "open_loop": open_loop_error(policy, ensemble, world, starts, weights, epsilon),
    }
