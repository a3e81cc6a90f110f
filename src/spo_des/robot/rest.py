"""When a held world is at rest, so that a tick may carry its state over unstepped.

A held Panda holds position (design.md §3.7): after the first held tick its joints
move by about 1e-11 rad a tick. Resting objects on the table settle to micrometres; the
groceries' cans keep turning at about 5e-4 rad/s in Bullet's rolling friction. The
defaults (``spo_des.core.constants``), measured when the hold was a velocity motor's
that let the arm creep at 3e-4 to 3e-3 rad/s, sit well above both (design.md §4.9).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from spo_des.models.protocols import RestThresholds

__all__ = ["RestThresholds", "Stillness", "at_rest"]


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
