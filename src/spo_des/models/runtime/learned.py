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

import dataclasses
import json
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from spo_des.core.constants import CONTACT_ERP, SOLVER_ITERATIONS
from spo_des.models.protocols import FloatArray
from spo_des.models.runtime.ensemble import EnsembleWorldModel, load_ensemble
from spo_des.models.runtime.mlp import NormalisedMLP, load_mlp
from spo_des.robot.control import COMMAND_SIZE
from spo_des.robot.physics import PhysicsConfig

POLICY_FILE = "policy.pt"
WORLD_MODEL_FILE = "world_model.pt"
CALIBRATION_FILE = "calibration.json"
CARD_FILE = "model_card.json"
FIGURE_FILE = "open_loop_error.png"

#: A task's ``policy_features``: ``states[N, d_s]`` → ``[N, f]``.
Features = Callable[[FloatArray], FloatArray]


def policy_inputs(states: FloatArray, features: Features | None) -> FloatArray:
    """The ``state`` view: the state, then the task's fixed features of it."""
    states = np.atleast_2d(np.asarray(states, dtype=np.float64))
    if features is None:
        return states
    return np.concatenate([states, features(states)], axis=1)


#: What the policy network reads of a state (``PolicyView``).
POLICY_VIEWS = ("state", "egocentric")

#: The ``egocentric`` view also reads ``asinh(feature / FEATURE_SCALE)``: a millimetre
#: of offset is then a unit of input, as it is a unit of the ``cartesian`` head's
#: ``asinh`` output (kp = 5/s times 1 mm is ``TWIST_SCALE``), so near the goal the
#: network maps like to like; linear in the features alone, a millimetre is a hundredth
#: of their spread and the arm stopped 3 mm short of the peg (docs/learned_models.md).
FEATURE_SCALE = 0.001

#: State components the ``egocentric`` view keeps whole: the fingers and the command.
_WHOLE = ("fingers", "gripper_cmd")


class PolicyView:
    """A fixed, parameter-free map from states to what the policy network reads.

    ``state``: the whole state, then the task's ``policy_features``. ``egocentric``:
    the features (each object's offset from the gripper or from its goal, and their yaw
    differences), then of the gripper and of every body only what does not tell one
    scene from another: its height and its tilt (its z axis in the world), and the
    fingers and the gripper command. No absolute x, y or yaw, no joint angles, no
    velocities: the expert's decision reads none of them except as differences (the
    joints are the command layer's business), and a network that sees them tells the
    training scenes apart by them and memorises them (docs/learned_models.md, "The
    policy's view").
    """

    def __init__(self, task: Any, kind: str) -> None:
        if kind not in POLICY_VIEWS:
            raise ValueError(f"policy view must be one of {POLICY_VIEWS}, got {kind!r}")
        self.kind = kind
        self.features: Features = task.policy_features
        whole: list[int] = []
        poses: list[int] = []
        for name, sl in task.components().items():
            if name in _WHOLE:
                whole += range(sl.start, sl.stop)
            elif name == "ee_pose" or name.endswith(".pose"):
                poses.append(sl.start)
        self.whole = np.asarray(whole, dtype=np.int64)
        self.poses = np.asarray(poses, dtype=np.int64)

    def __call__(self, states: FloatArray) -> FloatArray:
        states = np.atleast_2d(np.asarray(states, dtype=np.float64))
        if self.kind == "state":
            return policy_inputs(states, self.features)
        heights = states[:, self.poses + 2]
        # Each body's z axis in the world (its tilt), from the quaternion at pose[3:7].
        x, y, z, w = (states[:, self.poses + i] for i in range(3, 7))
        tilt = [2.0 * (x * z + w * y), 2.0 * (y * z - w * x), 1.0 - 2.0 * (x * x + y * y)]
        features = self.features(states)
        fine = np.arcsinh(features / FEATURE_SCALE)
        parts = [features, fine, heights, *tilt, states[:, self.whole]]
        return np.concatenate(parts, axis=1)


#: The policy network's output: ``joint`` is the action itself (7 joint velocities and
#: the gripper command); ``cartesian`` is the gripper's twist and command, which the
#: task's fixed joint-space layer (``Task.command_action``) turns into the action.
POLICY_HEADS = ("joint", "cartesian")


#: The ``cartesian`` head learns ``asinh(twist / TWIST_SCALE)`` per component, not the
#: twist: the expert's command is ``kp · error`` capped at 0.2 m/s (1.5 rad/s), so the
#: millimetres that decide a grasp or an insertion are a few mm/s in a target that
#: spans ±0.2 m/s, and a plain MSE fit leaves the arm parked a centimetre short
#: (measured: the policy's command there 0.00 m/s against the expert's 0.03). asinh is
#: linear below the scale (1 mm of error at kp = 5/s; 2.5 mrad at 4/s) and logarithmic
#: above it, so the fit is as exact near the goal as the goal needs.
TWIST_SCALE = np.array([0.005, 0.005, 0.005, 0.01, 0.01, 0.01])


def encode_command(commands: FloatArray) -> FloatArray:
    """What the ``cartesian`` policy network is trained on, from ``[N, 7]`` commands."""
    out = np.array(commands, dtype=np.float64)
    out[:, :6] = np.arcsinh(out[:, :6] / TWIST_SCALE)
    return out


#: A decoded twist never exceeds 1 m/s or 3 rad/s per component, about three times any
#: expert's cap (0.35 m/s, 1.5 rad/s): an untrained or extrapolating network cannot
#: overflow ``sinh``, and the joint layer's own scaling then keeps every joint inside
#: its velocity limit.
TWIST_LIMIT = np.array([1.0, 1.0, 1.0, 3.0, 3.0, 3.0])


def decode_command(outputs: FloatArray) -> FloatArray:
    """The command ``[N, 7]`` a ``cartesian`` network's outputs stand for."""
    out = np.array(outputs, dtype=np.float64)
    bound = np.arcsinh(TWIST_LIMIT / TWIST_SCALE)
    out[:, :6] = np.sinh(np.clip(out[:, :6], -bound, bound)) * TWIST_SCALE
    return out


class CommandLayer(Protocol):
    """What a ``cartesian`` policy needs of its task: the expert's own joint-space layer."""

    def command_action(self, states: FloatArray, commands: FloatArray) -> FloatArray: ...


def command_layer(task: Any, head: str) -> CommandLayer | None:
    """The joint-space layer a policy of ``head`` acts through: the task's, or none."""
    return task if head == "cartesian" else None


class LearnedPolicy:
    """``Policy``: the policy MLP, batched; float64 in and out.

    ``view`` maps the states to the network's inputs (``PolicyView``; none: the state).
    With ``layer`` (the ``cartesian`` head) the network outputs a Cartesian command and
    ``layer.command_action`` maps it to joint velocities; without, it outputs the action.
    """

    def __init__(
        self,
        net: NormalisedMLP,
        view: Features | None = None,
        layer: CommandLayer | None = None,
    ) -> None:
        self.net = net
        self.view = view
        self.layer = layer

    @property
    def head(self) -> str:
        return "joint" if self.layer is None else "cartesian"

    def act(self, states: FloatArray) -> FloatArray:
        """``states[N, d_s]`` → ``actions[N, d_a]``, the gripper command snapped to ±1.

        The world reads only the command's sign; snapping it here also keeps the world
        model's input inside its training data, where the command is always exactly ±1.
        """
        states = np.atleast_2d(np.asarray(states, dtype=np.float64))
        out = self.net(states if self.view is None else self.view(states))
        last = out.shape[1] - 1  # the gripper command comes last in both heads
        out[:, last] = np.where(out[:, last] > 0, 1.0, -1.0)
        if self.layer is None:
            return out
        return self.layer.command_action(states, decode_command(out))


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
    """``W = 1/max(var, floor)`` over the demonstrations' states
    (``src/spo_des/models/calibration/state.py``)."""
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


def _view_for(net: NormalisedMLP, task: Any, card: dict[str, Any], folder: Path) -> PolicyView:
    """The view the policy was trained on (``state`` for a card that names none)."""
    view = PolicyView(task, card["policy"].get("view", "state"))
    width = view(np.zeros((1, task.d_s))).shape[1]
    if net.spec.inputs != width:
        raise ValueError(
            f"{folder}: the policy reads {net.spec.inputs} inputs, the task's {view.kind!r} "
            f"view gives {width}"
        )
    return view


def trained_physics(card: Mapping[str, Any]) -> PhysicsConfig:
    """The ``physics:`` settings a checkpoint was trained under, as its model card says.

    A card written before the solver settings were recorded names only the substeps; its
    iterations and ERP were Bullet's defaults then (50 and 0.08), never changed."""
    collect = card["data"].get("collect", {})
    return PhysicsConfig(
        substeps=int(card["data"]["physics_substeps"]),
        solver_iterations=int(collect.get("solver_iterations", SOLVER_ITERATIONS)),
        contact_erp=float(collect.get("contact_erp", CONTACT_ERP)),
    )


def load_learned(
    checkpoint: str | Path,
    task: Any,
    control_dt_s: float | None = None,
    physics: PhysicsConfig | None = None,
) -> tuple[LearnedPolicy, LearnedWorldModel | EnsembleWorldModel]:
    """The two models of ``checkpoint``, checked against the task they will drive (and,
    given, the ``physics:`` settings of the world they will act in). A checkpoint trained
    with an ensemble (``ensemble.json``) gives the ensemble as its world model."""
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
    if physics is not None:
        trained = dataclasses.asdict(trained_physics(card))
        for name, value in dataclasses.asdict(physics).items():
            if not np.isclose(trained[name], value):
                raise ValueError(
                    f"{folder} was trained at physics.{name} = {trained[name]}; the scenario "
                    f"runs at {value} (train a checkpoint at these settings, or set "
                    f"physics.{name}: {trained[name]})"
                )
    policy_net = load_mlp(folder / POLICY_FILE)
    head = card["policy"].get("head", "joint")
    outputs = {"joint": task.d_a, "cartesian": COMMAND_SIZE}.get(head)
    if outputs is None or policy_net.spec.outputs != outputs:
        raise ValueError(
            f"{folder}: the policy's head {head!r} with {policy_net.spec.outputs} outputs "
            f"is not one of {POLICY_HEADS} for this task"
        )
    view = _view_for(policy_net, task, card, folder)
    policy = LearnedPolicy(policy_net, view, command_layer(task, head))
    ensemble = load_ensemble(folder)
    if ensemble is not None:
        return policy, ensemble
    return policy, LearnedWorldModel(load_mlp(folder / WORLD_MODEL_FILE))
