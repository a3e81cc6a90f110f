"""The learned cloud models and the checkpoint folder that holds them.

A checkpoint is a folder (``checkpoints/<task>/`` by default)::

    policy.pt            s → a           (NormalisedMLP, see ``mlp.py``)
    world_model.pt       (s, a) → Δs     next state = s + Δs
    calibration.json     ε-tube weights W from the same demonstrations
    model_card.json      data, sizes, epochs, losses, open-loop error against horizon
    open_loop_error.png  that error as a figure
    demonstrations.parquet  the data, when ``train`` collected it itself

The model card is written last (the folder is assembled under a temporary name and
renamed), so a folder with a card is complete.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from spo_des.constants import N_ARM_JOINTS
from spo_des.models.mlp import NormalisedMLP, load_mlp
from spo_des.models.protocols import FloatArray

POLICY_FILE = "policy.pt"
WORLD_MODEL_FILE = "world_model.pt"
CALIBRATION_FILE = "calibration.json"
CARD_FILE = "model_card.json"
FIGURE_FILE = "open_loop_error.png"

#: The gripper command's place in the action (after the seven joint velocities).
GRIPPER = N_ARM_JOINTS  # the action's gripper command follows the arm's joints


#: A task's ``policy_features``: ``states[N, d_s]`` → ``[N, f]``.
Features = Callable[[FloatArray], FloatArray]


def policy_inputs(states: FloatArray, features: Features | None) -> FloatArray:
    """What the policy network reads: the state, then the task's fixed features of it."""
    states = np.atleast_2d(np.asarray(states, dtype=np.float64))
    if features is None:
        return states
    return np.concatenate([states, features(states)], axis=1)


class LearnedPolicy:
    """``Policy``: the policy MLP, batched; float64 in and out."""

    def __init__(self, net: NormalisedMLP, features: Features | None = None) -> None:
        self.net = net
        self.features = features

    def act(self, states: FloatArray) -> FloatArray:
        """``states[N, d_s]`` → ``actions[N, d_a]``, the gripper command snapped to ±1.

        The world reads only the command's sign; snapping it here also keeps the world
        model's input inside its training data, where the command is always exactly ±1.
        """
        actions = self.net(policy_inputs(states, self.features))
        actions[:, GRIPPER] = np.where(actions[:, GRIPPER] > 0, 1.0, -1.0)
        return actions


class LearnedWorldModel:
    """``WorldModel``: the dynamics MLP predicts the change of state over one tick."""

    def __init__(self, net: NormalisedMLP) -> None:
        self.net = net

    def step(self, states: FloatArray, actions: FloatArray) -> FloatArray:
        """``states[N, d_s]``, ``actions[N, d_a]`` → ``next_states[N, d_s]``."""
        states = np.atleast_2d(np.asarray(states, dtype=np.float64))
        actions = np.atleast_2d(np.asarray(actions, dtype=np.float64))
        return states + self.net(np.concatenate([states, actions], axis=1))


@dataclass(frozen=True)
class StoredCalibration:
    """The calibration written beside a checkpoint: variance, floor and ``W``'s diagonal."""

    state_names: tuple[str, ...]
    variance: FloatArray
    floor: FloatArray
    weights: FloatArray

    def to_json(self) -> dict[str, Any]:
        return {
            "state_names": list(self.state_names),
            "variance": self.variance.tolist(),
            "floor": self.floor.tolist(),
            "weights": self.weights.tolist(),
        }


def calibration_from_states(
    states: FloatArray, floor: FloatArray, state_names: tuple[str, ...]
) -> StoredCalibration:
    """``W = 1/max(var, floor)`` over the demonstrations' states (``models/calibration.py``)."""
    variance = np.asarray(states, dtype=np.float64).var(axis=0)
    weights = 1.0 / np.maximum(variance, floor)
    return StoredCalibration(state_names, variance, np.asarray(floor, dtype=np.float64), weights)


def load_calibration(checkpoint: str | Path, variance_floor: float | None = None) -> FloatArray:
    """The verifier's weights from a checkpoint; a scenario's explicit floor replaces the task's."""
    data = json.loads((Path(checkpoint) / CALIBRATION_FILE).read_text())
    if variance_floor is None:
        return np.asarray(data["weights"], dtype=np.float64)
    return 1.0 / np.maximum(np.asarray(data["variance"], dtype=np.float64), float(variance_floor))


def read_card(checkpoint: str | Path) -> dict[str, Any]:
    result: dict[str, Any] = json.loads((Path(checkpoint) / CARD_FILE).read_text())
    return result


def is_complete(checkpoint: str | Path) -> bool:
    """A checkpoint folder counts once its model card (written last) is there."""
    return (Path(checkpoint) / CARD_FILE).is_file()


def _features_for(net: NormalisedMLP, task: Any, folder: Path) -> Features | None:
    """The task's policy features when the network was trained on them (its input size)."""
    width = policy_inputs(np.zeros((1, task.d_s)), task.policy_features).shape[1]
    if net.spec.inputs == width and width > task.d_s:
        return task.policy_features
    if net.spec.inputs == task.d_s:
        return None
    raise ValueError(f"{folder}: the policy reads {net.spec.inputs} inputs, the task gives {width}")


def load_learned(
    checkpoint: str | Path, task: Any, control_dt_s: float | None = None
) -> tuple[LearnedPolicy, LearnedWorldModel]:
    """The two models of ``checkpoint``, checked against the task they will drive."""
    folder = Path(checkpoint)
    if not is_complete(folder):
        raise FileNotFoundError(f"{folder} is not a trained checkpoint (no {CARD_FILE})")
    card = read_card(folder)
    if card["task"] != task.name or tuple(card["state_names"]) != task.state_names():
        raise ValueError(f"{folder} was trained for task {card['task']!r}, not {task.name!r}")
    trained_dt = card["data"]["control_dt_s"]
    if control_dt_s is not None and not np.isclose(trained_dt, control_dt_s):
        raise ValueError(
            f"{folder} was trained at Δt = {trained_dt} s; the scenario runs at {control_dt_s} s"
        )
    policy_net = load_mlp(folder / POLICY_FILE)
    policy = LearnedPolicy(policy_net, _features_for(policy_net, task, folder))
    world_model = LearnedWorldModel(load_mlp(folder / WORLD_MODEL_FILE))
    return policy, world_model
