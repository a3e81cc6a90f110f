"""The quaternion helpers on single quaternions: PyBullet's conventions, exact signs."""

from __future__ import annotations

import math

import numpy as np
import pytest

from spo_des.robot.bullet import pb
from spo_des.robot.geometry import (
    IDENTITY,
    canonical,
    conjugate,
    distance_xy,
    from_euler,
    multiply,
    rotation_error,
    wrap_quarter_turn,
    yaw_of,
    z_axis,
)

ANGLES = [(0.3, -0.2, 1.1), (math.pi, 0.0, -2.5), (0.0, 0.0, 0.0), (-1.0, 0.4, 3.0)]


@pytest.mark.parametrize("rpy", ANGLES)
def test_from_euler_matches_pybullet(rpy: tuple[float, float, float]) -> None:
    assert from_euler(*rpy) == pytest.approx(pb.getQuaternionFromEuler(rpy), abs=1e-12)


@pytest.mark.parametrize("yaw", [-3.0, -0.5, 0.0, 0.7, 3.1])
def test_yaw_of_an_upright_or_flipped_body(yaw: float) -> None:
    assert yaw_of(from_euler(0.0, 0.0, yaw)) == pytest.approx(yaw)
    # The gripper pointing down (roll π) keeps the heading of its x axis.
    assert yaw_of(from_euler(math.pi, 0.0, yaw)) == pytest.approx(yaw)


def test_canonical_picks_the_reference_side() -> None:
    q = (0.1, -0.2, 0.3, -0.9)
    assert canonical(q) == (-0.1, 0.2, -0.3, 0.9)
    assert canonical(q, (0.0, 0.0, 0.0, -1.0)) == q


def test_multiply_by_the_conjugate_is_the_identity() -> None:
    q = from_euler(0.3, -0.2, 1.1)
    assert multiply(q, conjugate(q)) == pytest.approx(IDENTITY, abs=1e-15)


def test_rotation_error_is_the_axis_angle_between_two_orientations() -> None:
    current = from_euler(math.pi, 0.0, 0.2)
    target = from_euler(math.pi, 0.0, 0.5)
    # Turning the heading by +0.3 rad is a rotation about world z.
    assert rotation_error(target, current) == pytest.approx((0.0, 0.0, 0.3), abs=1e-12)
    assert rotation_error(current, current) == pytest.approx((0.0, 0.0, 0.0), abs=1e-15)


def test_z_axis_wrap_and_distance() -> None:
    assert z_axis(IDENTITY) == (0.0, 0.0, 1.0)
    assert z_axis(from_euler(math.pi, 0.0, 0.0)) == pytest.approx((0.0, 0.0, -1.0))
    assert wrap_quarter_turn(math.pi / 2 + 0.1) == pytest.approx(0.1)
    assert wrap_quarter_turn(-math.pi / 4) == pytest.approx(-math.pi / 4)
    assert distance_xy((3.0, 4.0, 9.0), (0.0, 0.0, -9.0)) == 5.0


def test_yaw_of_agrees_with_numpy_bit_for_bit() -> None:
    rng = np.random.default_rng(0)
    quats = rng.normal(size=(200, 4))
    quats /= np.linalg.norm(quats, axis=1, keepdims=True)
    for q in quats:
        x, y, z, w = q
        expected = np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
        assert yaw_of(q.tolist()) == float(expected)
