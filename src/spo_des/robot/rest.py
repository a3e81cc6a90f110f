"""When a held world is at rest, so that a tick may carry its state over unstepped.

A Panda held by its velocity motors is never exactly still: the motors are solved
as soft constraints against gravity, and the arm creeps at about 3e-4 to 3e-3 rad/s
for as long as a hold lasts, carrying a grasped object with it. Resting objects on
the table settle to 1e-9 m/s and below. The defaults (``spo_des.core.constants``) sit just
above that creep, so a hold that has stopped the arm counts as at rest; a scenario
that wants the creep simulated leaves ``control.quiescence.skip_holds`` off
(design.md §4.9).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Protocol

import numpy as np


class RestThresholds(Protocol):
    """Speeds below which every part of the cell counts as at rest (all strict ``<``).

    ``spo_des.scenario.QuiescenceConfig`` is one, with the measured defaults of
    ``spo_des.core.constants``.
    """

    @property
    def joint_vel_rad_s(self) -> float: ...
    @property
    def finger_vel_m_s(self) -> float: ...
    @property
    def linear_m_s(self) -> float: ...
    @property
    def angular_rad_s(self) -> float: ...


def _below(values: Sequence[float], limit: float) -> bool:
    return all(-limit < v < limit for v in values)


def at_rest(
    values: Sequence[float],
    joint_vel: slice,
    finger_vel: slice,
    body_vels: Sequence[slice],
    rest: RestThresholds,
) -> bool:
    """Whether the state ``values`` (a list, in the task's layout) is at rest.

    ``body_vels`` are the velocity slices (linear then angular, 3 each) of the task's
    movable objects; fixed objects have no velocity to check.
    """
    if not _below(values[joint_vel], rest.joint_vel_rad_s):
        return False
    if not _below(values[finger_vel], rest.finger_vel_m_s):
        return False
    for part in body_vels:
        velocity = values[part]
        if not (_below(velocity[:3], rest.linear_m_s) and _below(velocity[3:], rest.angular_rad_s)):
            return False
    return True


class Stillness:
    """Whether a state vector of a task is at rest: ``at_rest`` on its own slices.

    ``components`` is the task's layout (``Task.components``); its movable objects are
    those with a ``NAME.vel`` component.
    """

    def __init__(self, components: Mapping[str, slice], rest: RestThresholds) -> None:
        self.joint_vel = components["joint_vel"]
        self.finger_vel = components["finger_vel"]
        self.body_vels = tuple(part for name, part in components.items() if name.endswith(".vel"))
        self.rest = rest

    def __call__(self, state: np.ndarray) -> bool:
        return at_rest(state.tolist(), self.joint_vel, self.finger_vel, self.body_vels, self.rest)
