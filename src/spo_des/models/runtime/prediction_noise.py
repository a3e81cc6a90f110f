"""The degraded oracle: the replica's predicted states with seeded error of a set size.

A model-accuracy axis needs a world model whose error is known and nothing else about
it changes. The oracle's rollout runs as it always does (the expert acts on the
replica's clean states, so the actions stay the expert's); only the states the chunk
reports carry an error ``δ``. Its size is in the units of the tube the edge verifies
with: one draw is ``size·z/√(W·d)`` per component, ``z`` standard normal, so
``E[δᵀWδ] = size²`` whatever ``W`` is (design.md §4.8).

``random_walk`` adds one such draw per world-model step, so the error after k steps
has RMS ``size·√k``, the way a learned model's error compounds along a chunk;
``constant`` gives every predicted state its own draw of RMS ``size``. A state the
model did not predict (the observation a chunk starts from) carries none.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from spo_des.models.protocols import FloatArray

GROWTHS = ("random_walk", "constant")


class PredictionNoise:
    """Draws every error from the generator it was given (the episode's ``model`` stream)."""

    def __init__(
        self, rng: np.random.Generator, weights: FloatArray, *, size: float, growth: str
    ) -> None:
        if growth not in GROWTHS:
            raise ValueError(f"growth must be one of {GROWTHS}, got {growth!r}")
        weights = np.asarray(weights, dtype=np.float64)
        self.rng = rng
        self.growth = growth
        self.size = float(size)
        #: Per-component standard deviation of one draw: ``size/√(W·d)``.
        self.scale = size / np.sqrt(weights * weights.shape[0])

    def spread(self, model_steps: Sequence[int]) -> FloatArray:
        """The RMS error ``perturb`` gives a state ``model_steps[j]`` steps from its
        observation: ``size·√k`` for a random walk, ``size`` for constant, 0 at k = 0."""
        steps = np.asarray(model_steps, dtype=np.float64)
        if self.growth == "constant":
            return np.where(steps > 0, self.size, 0.0)
        return self.size * np.sqrt(steps)

    def perturb(self, states: FloatArray, model_steps: Sequence[int]) -> FloatArray:
        """``states[j]`` plus the error after ``model_steps[j]`` world-model steps."""
        steps = np.asarray(model_steps, dtype=np.intp)
        out = np.array(states, dtype=np.float64, copy=True)
        predicted = steps > 0
        if not predicted.any():
            return out
        if self.growth == "constant":
            draws = self.rng.standard_normal((int(predicted.sum()), out.shape[1]))
            out[predicted] += draws * self.scale
            return out
        walk = np.cumsum(self.rng.standard_normal((int(steps.max()), out.shape[1])), axis=0)
        out[predicted] += walk[steps[predicted] - 1] * self.scale
        return out
