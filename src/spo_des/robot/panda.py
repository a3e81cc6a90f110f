"""Franka Panda constants (from PyBullet's ``franka_panda/panda.urdf``) and kinematics.

The limits are the URDF's; the home posture puts the gripper pointing down about
half a metre in front of the base.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from spo_des.core.constants import N_ARM_JOINTS
from spo_des.models.protocols import FloatArray
from spo_des.robot.bullet import data_path, pb

ARM_JOINTS = (0, 1, 2, 3, 4, 5, 6)
FINGER_JOINTS = (9, 10)
ALL_JOINTS = ARM_JOINTS + FINGER_JOINTS
#: The gripper pointing straight down, heading +x (its orientation at HOME_Q); end-effector
#: quaternions are kept on this one's side so that their sign never flips in a task.
EE_DOWN_QUAT = (1.0, 0.0, 0.0, 0.0)
#: ``panda_grasptarget``: between the finger pads, 10.5 cm beyond the hand.
EE_LINK = 11

ARM_FORCE_LIMIT = (87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0)
#: The hold's position servo (design.md §3.7): a tick whose arm command is all zeros
#: holds the joints at the pose where the hold began with PyBullet's position motor, at
#: the arm's force limits. Its position gain is the share of the position error one
#: substep corrects (force permitting), its velocity gain that of the speed: with both 1
#: a hold entered at 0.47 rad/s is below 1e-3 rad/s within 2 ticks and moves less than
#: 1e-9 rad a tick from the 7th on, where the velocity motors let the arm creep at 5e-4
#: rad/s for as long as the hold lasts (docs/performance.md, "The hold").
HOLD_POSITION_GAIN = 1.0
HOLD_VELOCITY_GAIN = 1.0
ARM_VEL_LIMIT = np.array([2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61])
HOME_Q = (0.0, -0.3, 0.0, -2.2, 0.0, 1.9, np.pi / 4)

FINGER_OPEN_M = 0.04
FINGER_CLOSED_M = 0.0
FINGER_VEL_LIMIT = 0.2
#: The URDF's finger effort limit; with friction 1 on the pads it holds far more than a block.
GRIP_FORCE_N = 20.0
#: The gear that couples the fingers (the URDF's mimic joint) resists up to this force.
FINGER_COUPLING_FORCE_N = 50.0
GRIPPER_OPEN = 1.0
GRIPPER_CLOSED = -1.0
#: The finger pads' gap is the sum of the two finger positions minus this (measured:
#: closed on the 4.5 cm cube, the fingers sit at 2 × 0.0236 m).
PAD_GAP_OFFSET_M = 0.0022
#: Hand plus both fingers: the mass an impulse on the end-effector is taken to move.
EE_MASS_KG = 1.01


def jacobian(client: int, robot: int, q: Sequence[float]) -> FloatArray:
    """6×7 end-effector Jacobian (linear rows first) at joint positions ``q`` (9 values).

    calculateJacobian takes the joint positions as arguments and does not read the
    body's current state, so no joint reset is needed before a query.
    """
    zeros = [0.0] * len(ALL_JOINTS)
    lin, ang = pb.calculateJacobian(
        robot, EE_LINK, [0.0, 0.0, 0.0], list(q), zeros, zeros, physicsClientId=client
    )
    return np.array([row[:N_ARM_JOINTS] for row in lin + ang])


class Kinematics:
    """A kinematics-only DIRECT client (never stepped) owned by a policy."""

    def __init__(self) -> None:
        self.client = pb.connect(pb.DIRECT)
        pb.setAdditionalSearchPath(data_path(), physicsClientId=self.client)
        self.robot = pb.loadURDF(
            "franka_panda/panda.urdf",
            useFixedBase=True,
            flags=pb.URDF_IGNORE_VISUAL_SHAPES,  # never drawn
            physicsClientId=self.client,
        )

    def jacobian(self, q: Sequence[float]) -> FloatArray:
        """6×7 Jacobian at ``q`` (7 arm + 2 finger positions)."""
        return jacobian(self.client, self.robot, q)

    def close(self) -> None:
        """Disconnect the client (idempotent)."""
        if self.client >= 0:
            pb.disconnect(physicsClientId=self.client)
            self.client = -1
