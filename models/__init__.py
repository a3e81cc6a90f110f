"""Policies and world models: the oracle (expert + PyBullet replica) and learned MLPs."""

from spo_des.models.protocols import FloatArray, Policy, WorldModel

__all__ = ["FloatArray", "Policy", "WorldModel"]
