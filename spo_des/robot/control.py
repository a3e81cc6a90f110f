"""Cartesian targets to joint velocities: damped least squares on the Panda's Jacobian.

Experts decide *where* the gripper should go from the state; this module decides how
the joints move to get there, batched over states. It is stateless apart from its
kinematics-only PyBullet client, so it keeps the expert a pure function of the state.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from spo_des.models.protocols import FloatArray
from spo_des.robot import panda
from spo_des.robot.geometry import from_euler, rotation_error


@dataclass(frozen=True)
class CartesianGains:
    """Proportional gains with speed caps, and the DLS damping and null-space pull."""

    kp_pos_per_s: float = 5.0
    v_max_m_s: float = 0.2
    kp_rot_per_s: float = 4.0
    w_max_rad_s: float = 1.5
    damping: float = 0.05
    null_gain_per_s: float = 0.5
    #: Fraction of the URDF joint velocity limits the expert may command.
    vel_limit_fraction: float = 0.9


def _cap(v: FloatArray, v_max: float) -> FloatArray:
    """Scale rows of ``v`` down so that none is longer than ``v_max``."""
    norm = np.linalg.norm(v, axis=-1, keepdims=True)
    return v * np.minimum(1.0, v_max / np.maximum(norm, 1e-12))


class CartesianController:
    """Maps gripper pose targets to the 7 joint velocities that approach them."""

    def __init__(self, gains: CartesianGains = CartesianGains()) -> None:
        self.gains = gains
        self.kinematics = panda.Kinematics()
        self._rest = np.asarray(panda.HOME_Q)
        self._limit = panda.ARM_VEL_LIMIT * gains.vel_limit_fraction
        self._damping_eye = (gains.damping**2) * np.eye(6)
        self._eye_arm = np.eye(panda.N_ARM)

    def joint_velocities(
        self,
        q: FloatArray,
        ee_pose: FloatArray,
        target_pos: FloatArray,
        target_quat: FloatArray,
    ) -> FloatArray:
        """``q[N, 9]``, ``ee_pose[N, 7]``, targets ``[N, 3]``/``[N, 4]`` → ``dq[N, 7]``."""
        g = self.gains
        v = _cap(g.kp_pos_per_s * (target_pos - ee_pose[:, :3]), g.v_max_m_s)
        w = _cap(g.kp_rot_per_s * rotation_error(target_quat, ee_pose[:, 3:]), g.w_max_rad_s)
        twist = np.concatenate([v, w], axis=1)
        out = np.empty((q.shape[0], panda.N_ARM))
        for i in range(q.shape[0]):
            out[i] = self._dls(q[i], twist[i])
        return out

    def _dls(self, q: FloatArray, twist: FloatArray) -> FloatArray:
        """One row: DLS solution plus a null-space pull towards the home posture."""
        g = self.gains
        jac = self.kinematics.jacobian(q)
        # J⁺ = Jᵀ(JJᵀ + λ²I)⁻¹, and (JJᵀ + λ²I) is symmetric, so J⁺ = solve(·, J)ᵀ.
        pinv = np.linalg.solve(jac @ jac.T + self._damping_eye, jac).T
        null = (self._eye_arm - pinv @ jac) @ (g.null_gain_per_s * (self._rest - q[:7]))
        dq = pinv @ twist + null
        # Uniform scaling keeps the Cartesian direction when a joint would saturate.
        ratio = np.max(np.abs(dq) / self._limit)
        return dq / max(1.0, float(ratio))

    def close(self) -> None:
        """Release the kinematics client."""
        self.kinematics.close()


class TopDownGrasper:
    """The tasks' shared last mile: Cartesian targets → an action, gripper pointing down.

    A task's expert decides, from the state alone, where the gripper should go (position,
    yaw) and whether it should be closed; this turns that into 7 joint velocities by
    damped least squares plus the gripper command. The kinematics client opens on the
    first call, so a task that never runs its expert never loads the IK arm.
    """

    def __init__(self, gains: CartesianGains | None = None) -> None:
        self.gains = gains if gains is not None else CartesianGains()
        self._controller: CartesianController | None = None

    def action(
        self, views: dict[str, FloatArray], pos: FloatArray, yaw: FloatArray, gripper: FloatArray
    ) -> FloatArray:
        """``[N, 8]`` actions reaching ``pos [N, 3]`` at heading ``yaw [N]``."""
        if self._controller is None:
            self._controller = CartesianController(self.gains)
        quat = from_euler(np.full_like(yaw, np.pi), np.zeros_like(yaw), yaw)
        q = np.concatenate([views["joint_pos"], views["fingers"]], axis=1)
        dq = self._controller.joint_velocities(q, views["ee_pose"], pos, quat)
        return np.concatenate([dq, gripper[:, None]], axis=1)

    def close(self) -> None:
        """Release the kinematics client, if one was opened."""
        if self._controller is not None:
            self._controller.close()
            self._controller = None
