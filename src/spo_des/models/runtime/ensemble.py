"""The ensemble world model: M learned members, their mean the prediction, their
disagreement the predicted error (design.md §3.12).

Each member is a one-step world model ``(s, a) → Δs`` trained by the same recipe on its
own seed and its own draw of the training scenes (``training/ensemble.py``). The
ensemble steps as one model: ``s' = s + mean_m Δs_m``, so a rollout, the tube's
calibration and the verifier see an ordinary ``WorldModel``.

Its spread is read along a rollout: every member runs its own trajectory from the
rollout's origin through the same actions, and the variance ``v_ji`` of their states
(component i, j steps in) is how unsure the ensemble is there. Members agree more
with each other than with the truth, so the variance is scaled per component by
``a_i`` (calibrated on held-out rollouts: ``a_i² = Σ err² / Σ v``, the realised squared
error of the mean against the members' variance). The spread of state j in a tube of
weights ``W`` is then ``σ_j = √(Σ_i W_i a_i² v_ji)``: the predicted RMS of the tube's
weighted distance ``e``, in any tube, the residual one included.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from spo_des.models.protocols import FloatArray, SpreadQuery
from spo_des.models.runtime.mlp import NormalisedMLP, load_mlp

#: Beside a checkpoint's ``world_model.pt`` (member 0): the other members and the scale.
ENSEMBLE_FILE = "ensemble.json"


def member_file(index: int) -> str:
    """Member 0 is the checkpoint's ``world_model.pt``; member i > 0 ``world_model.i.pt``."""
    return "world_model.pt" if index == 0 else f"world_model.{index}.pt"


class EnsembleWorldModel:
    """``WorldModel`` and ``RolloutSpreadModel``: M one-step MLPs, batched, float64."""

    def __init__(self, members: Sequence[NormalisedMLP], scale: FloatArray | None = None) -> None:
        if len(members) < 2:
            raise ValueError(f"an ensemble needs at least 2 members, got {len(members)}")
        self.members = list(members)
        outputs = self.members[0].spec.outputs
        self.scale = np.ones(outputs) if scale is None else np.asarray(scale, dtype=np.float64)
        if self.scale.shape != (outputs,):
            raise ValueError(f"the spread's scale has shape {self.scale.shape}, not ({outputs},)")

    def step(self, states: FloatArray, actions: FloatArray) -> FloatArray:
        """``states[N, d_s]``, ``actions[N, d_a]`` → the members' mean next state."""
        states = np.atleast_2d(np.asarray(states, dtype=np.float64))
        inputs = np.concatenate([states, np.atleast_2d(actions)], axis=1)
        return states + np.mean([net(inputs) for net in self.members], axis=0)

    def member_rollouts(self, origin: FloatArray, actions: FloatArray) -> FloatArray:
        """Every member's own trajectory: ``origin[N, d_s]`` and ``actions[n, N, d_a]`` →
        states ``[n + 1, M, N, d_s]``."""
        origin = np.atleast_2d(np.asarray(origin, dtype=np.float64))
        states = np.broadcast_to(origin, (len(self.members), *origin.shape)).copy()
        out = [states]
        for action in np.asarray(actions, dtype=np.float64):
            states = np.stack(
                [
                    s + net(np.concatenate([s, action], axis=1))
                    for net, s in zip(self.members, states, strict=True)
                ]
            )
            out.append(states)
        return np.asarray(out)

    def variance(self, origin: FloatArray, actions: FloatArray) -> FloatArray:
        """The members' variance (unbiased) along the actions: ``[n + 1, N, d_s]``, taken
        about member 0 (the variance does not change, and it is exactly 0 where they agree)."""
        states = self.member_rollouts(origin, actions)
        return (states - states[:, :1]).var(axis=1, ddof=1)

    def spread_of(self, variance: FloatArray, weights: FloatArray) -> FloatArray:
        """``σ = √(Σ_i W_i a_i² v_i)`` over the last axis of ``variance``."""
        return np.sqrt((np.asarray(weights) * self.scale**2 * variance).sum(axis=-1))

    def rollout_spread(self, query: SpreadQuery) -> FloatArray:
        """σ_j of the chunk's states, from the members' variance along the rollout."""
        actions = np.asarray(query.actions, dtype=np.float64)[:, None, :]
        variance = self.variance(query.origin[None, :], actions)[:, 0]  # [n + 1, d_s]
        steps = np.asarray(query.model_steps, dtype=np.intp)
        return self.spread_of(variance[steps], query.weights)


def write_ensemble(folder: Path, members: Sequence[NormalisedMLP], meta: dict[str, Any]) -> None:
    """Members 1… as ``world_model.i.pt`` and ``ensemble.json`` (member 0 is written by the
    checkpoint itself); ``meta`` holds the scale and how it was calibrated."""
    from spo_des.core.storage import atomic_write_json
    from spo_des.models.runtime.mlp import save_mlp

    for index, member in enumerate(members):
        if index:
            save_mlp(member, folder / member_file(index))
    files = [member_file(i) for i in range(len(members))]
    atomic_write_json(folder / ENSEMBLE_FILE, {"members": files, **meta})


def load_ensemble(folder: Path) -> EnsembleWorldModel | None:
    """The checkpoint's ensemble, or ``None`` for a checkpoint of one world model."""
    path = folder / ENSEMBLE_FILE
    if not path.is_file():
        return None
    data = json.loads(path.read_text())
    members = [load_mlp(folder / name) for name in data["members"]]
    return EnsembleWorldModel(members, np.asarray(data["spread_scale"], dtype=np.float64))
