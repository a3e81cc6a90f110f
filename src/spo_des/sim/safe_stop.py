"""SafeStop: the action the robot holds with when no verified action is available (design.md §3.7).

Two modes. ``zero_velocity`` is the paper's hold: every arm joint is commanded to rest
at once. ``jerk_limited`` decelerates each arm joint to rest within per-joint
acceleration and jerk limits, as the paper's hardware remark asks of a real arm.

The jerk-limited hold must stay a pure function of the state (the cloud replays it to
predict where a hold ends, and learned world models learn it), and the state carries
joint velocities but no accelerations. So at every tick the hold plans, per joint, the
time-optimal jerk-limited profile from the current velocity and zero acceleration to
rest, and commands that profile's velocity one tick ahead. Consequences, checked by
``tests/test_safe_stop.py``:

* tick-level acceleration ``|Δv|/Δt`` is the profile's mean acceleration over a tick,
  so it never exceeds the acceleration limit;
* a hold's per-tick acceleration only falls from one tick to the next, so the
  tick-level jerk within a hold is at most ``min(a_max/Δt, j_max/2)``;
* restarting from zero acceleration every tick caps the deceleration at ``j_max·Δt/2``.
  With the Panda's limits at 50 Hz that cap (75 rad/s² on joint 1) is far above the
  acceleration limit, so the stop is acceleration-limited; a scenario with a much
  lower jerk limit gets a slower, still bounded, stop.

Each joint stops on its own profile (joints with less speed stop sooner); the limits
bound the commanded velocities, and what the servo then executes is measured by the
episode's safety metrics.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Protocol

import numpy as np

from spo_des.core.constants import N_ARM_JOINTS
from spo_des.models.protocols import FloatArray
from spo_des.robot.rest import RestThresholds, Stillness

if TYPE_CHECKING:
    from spo_des.robot.task import Task
    from spo_des.scenario.sections import EdgeConfig

SAFE_STOP_MODES = ("zero_velocity", "jerk_limited")
#: A hold that has not reached rest after this many ticks is a modelling error.
MAX_STOP_TICKS = 10_000
#: Held ticks the cloud predicts at most after the hold commands rest, while the world
#: settles (design.md §3.5): the position hold stops 0.5 rad/s in about two.
MAX_SETTLE_TICKS = 10


def next_velocity(
    velocity: FloatArray, accel_rad_s2: FloatArray, jerk_rad_s3: FloatArray, dt_s: float
) -> FloatArray:
    """Velocity ``dt_s`` into the jerk-limited stop of each joint from (``velocity``, a = 0).

    The profile ramps the deceleration up at the jerk limit to ``peak`` =
    min(a_max, √(|v|·j_max)), holds it, and ramps it down so that velocity and
    acceleration reach zero together (the classic double-S stop).
    """
    speed = np.abs(velocity)
    peak = np.minimum(accel_rad_s2, np.sqrt(speed * jerk_rad_s3))
    moving = peak > 0.0
    peak = np.where(moving, peak, 1.0)  # placeholder where the joint is already at rest
    ramp_s = peak / jerk_rad_s3
    cruise_s = np.maximum(speed / peak - ramp_s, 0.0)
    total_s = 2.0 * ramp_s + cruise_s
    t = dt_s
    removed = np.where(
        t <= ramp_s,
        0.5 * jerk_rad_s3 * t * t,
        np.where(
            t <= ramp_s + cruise_s,
            0.5 * peak * ramp_s + peak * (t - ramp_s),
            speed - 0.5 * jerk_rad_s3 * np.maximum(total_s - t, 0.0) ** 2,
        ),
    )
    remaining = np.where(moving & (t < total_s), np.clip(speed - removed, 0.0, speed), 0.0)
    return np.sign(velocity) * remaining


class SafeStop:
    """The hold action of a state: arm joint velocities to command, gripper unchanged.

    ``settled`` tells whether a held state is at rest (every speed below the scenario's
    ``control.quiescence`` thresholds), so that the cloud predicts a hold until the
    world is as still as the edge will find it (design.md §3.5).
    """

    def __init__(
        self,
        mode: str,
        *,
        joint_vel: slice,
        gripper_cmd: slice,
        dt_s: float,
        accel_rad_s2: Sequence[float],
        jerk_rad_s3: Sequence[float],
        stillness: Stillness | None = None,
    ) -> None:
        if mode not in SAFE_STOP_MODES:
            raise ValueError(f"safe_stop {mode!r}: expected one of {', '.join(SAFE_STOP_MODES)}")
        self.mode = mode
        self.joint_vel = joint_vel
        self.gripper_cmd = gripper_cmd
        self.dt_s = dt_s
        self.accel_rad_s2 = np.asarray(accel_rad_s2, dtype=np.float64)
        self.jerk_rad_s3 = np.asarray(jerk_rad_s3, dtype=np.float64)
        self.stillness = stillness

    def settled(self, state: FloatArray) -> bool:
        """Whether ``state`` is at rest; without thresholds every held state is."""
        return self.stillness is None or self.stillness(state)

    def __call__(self, state: FloatArray) -> FloatArray:
        gripper = state[self.gripper_cmd]
        if self.mode == "zero_velocity":
            return np.concatenate([np.zeros(N_ARM_JOINTS), gripper])
        arm = next_velocity(state[self.joint_vel], self.accel_rad_s2, self.jerk_rad_s3, self.dt_s)
        return np.concatenate([arm, gripper])

    def ticks_to_rest(self, velocity: FloatArray) -> int:
        """Hold ticks from ``velocity`` until the command is rest, if the servo tracked exactly."""
        if self.mode == "zero_velocity":
            return 1
        for ticks in range(1, MAX_STOP_TICKS + 1):
            velocity = next_velocity(velocity, self.accel_rad_s2, self.jerk_rad_s3, self.dt_s)
            if not np.any(velocity):
                return ticks
        raise RuntimeError(f"SafeStop did not reach rest within {MAX_STOP_TICKS} ticks")


def make_safe_stop(
    task: Task, edge_config: EdgeConfig, dt_s: float, rest: RestThresholds
) -> SafeStop:
    """The scenario's SafeStop for ``task`` from its ``edge`` section; ``rest``: the
    speeds of a world at rest (``control.quiescence``)."""
    components = task.components()
    limits = edge_config.safe_stop_limits
    return SafeStop(
        edge_config.safe_stop,
        joint_vel=components["joint_vel"],
        gripper_cmd=components["gripper_cmd"],
        dt_s=dt_s,
        accel_rad_s2=limits.accel_rad_s2,
        jerk_rad_s3=limits.jerk_rad_s3,
        stillness=Stillness(components, rest),
    )


class HoldAction(Protocol):
    """A hold: the action of a state, and whether a held state has come to rest."""

    def __call__(self, state: FloatArray) -> FloatArray: ...

    def settled(self, state: FloatArray) -> bool: ...


def hold_until_rest(
    step: Callable[[FloatArray, FloatArray], FloatArray],
    hold: HoldAction,
    state: FloatArray,
) -> FloatArray:
    """Apply the hold through ``step`` until the world it holds is at rest.

    First until the hold commands the arm at rest (that tick included: one tick for
    ``zero_velocity``, several for ``jerk_limited``), then on while the held state is
    not ``settled``, at most ``MAX_SETTLE_TICKS`` more: the position hold brings an arm
    stopped in motion back to where the hold began within a few ticks, and the fingers
    and a grasped object settle with it. The cloud starts a chunk requested as the robot
    begins to hold from this state (design.md §3.5), the state the edge then rests in.
    """
    for _ in range(MAX_STOP_TICKS):
        action = hold(state)
        state = step(state, action)
        if not np.any(action[:N_ARM_JOINTS]):
            break
    else:
        raise RuntimeError(f"SafeStop did not reach rest within {MAX_STOP_TICKS} ticks")
    for _ in range(MAX_SETTLE_TICKS):
        if hold.settled(state):
            break
        state = step(state, hold(state))
    return state
