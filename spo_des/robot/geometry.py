"""Batched quaternion helpers (PyBullet's x, y, z, w order) for the expert and the state.

Written in plain numpy over the last axis so that the expert can work on ``N`` states
at once without a per-row library call.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from spo_des.models.protocols import FloatArray

IDENTITY = (0.0, 0.0, 0.0, 1.0)


def canonical(q: FloatArray, reference: Sequence[float] = IDENTITY) -> FloatArray:
    """Of ``q`` and ``−q`` (one rotation), the one on ``reference``'s side.

    The state must hold one sign, and the sign must not flip while the body moves
    smoothly, or a tracking error would jump by 2. Hence a reference orientation the
    body stays well within a half turn of, not a fixed ``w ≥ 0`` rule: a gripper that
    points down sits exactly on the ``w = 0`` boundary.
    """
    dot = np.sum(q * np.asarray(reference), axis=-1, keepdims=True)
    return np.where(dot < 0.0, -q, q)


def conjugate(q: FloatArray) -> FloatArray:
    """Inverse rotation of a unit quaternion."""
    return q * np.array([-1.0, -1.0, -1.0, 1.0])


def multiply(a: FloatArray, b: FloatArray) -> FloatArray:
    """Hamilton product ``a ⊗ b`` (apply ``b`` first, then ``a``)."""
    ax, ay, az, aw = a[..., 0], a[..., 1], a[..., 2], a[..., 3]
    bx, by, bz, bw = b[..., 0], b[..., 1], b[..., 2], b[..., 3]
    return np.stack(
        [
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz,
        ],
        axis=-1,
    )


def from_euler(roll: FloatArray, pitch: FloatArray, yaw: FloatArray) -> FloatArray:
    """Quaternion of fixed-axis x-y-z Euler angles (PyBullet's getQuaternionFromEuler)."""
    cr, sr = np.cos(roll / 2), np.sin(roll / 2)
    cp, sp = np.cos(pitch / 2), np.sin(pitch / 2)
    cy, sy = np.cos(yaw / 2), np.sin(yaw / 2)
    return np.stack(
        [
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
            cr * cp * cy + sr * sp * sy,
        ],
        axis=-1,
    )


def yaw_of(q: FloatArray) -> FloatArray:
    """Rotation about world z of the body's x axis (heading), valid for any tilt."""
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def z_axis(q: FloatArray) -> FloatArray:
    """World direction of the body's local z axis."""
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.stack(
        [2.0 * (x * z + w * y), 2.0 * (y * z - w * x), 1.0 - 2.0 * (x * x + y * y)], axis=-1
    )


def rotation_error(target: FloatArray, current: FloatArray) -> FloatArray:
    """Axis·angle (world frame) that turns ``current`` into ``target``."""
    d = canonical(multiply(target, conjugate(current)))
    vec = d[..., :3]
    sin_half = np.linalg.norm(vec, axis=-1, keepdims=True)
    angle = 2.0 * np.arctan2(sin_half, d[..., 3:4])
    scale = np.where(sin_half > 1e-12, angle / np.maximum(sin_half, 1e-12), 2.0)
    return vec * scale


def wrap_quarter_turn(angle: FloatArray) -> FloatArray:
    """``angle`` folded into [−π/4, π/4): a square block looks the same every 90°."""
    return (angle + np.pi / 4) % (np.pi / 2) - np.pi / 4
