"""DAgger rounds: the learner drives, the expert labels every state it visits.

Behaviour cloning sees only the states an (at most slightly perturbed) expert visits;
a learned policy's small errors compound into states it has never seen (Ross et al.,
2011). The expert is a pure function of the state, so it can label any state: in round
``i`` the executed action at each tick is the expert's with probability ``β_i`` and
the current learner's otherwise (a per-tick mixture), and every visited state is
recorded with the expert's clean answer as its label. The rows go into the same table
as the demonstrations, with ``round = i``, and the next policy trains on all of them.

The learner's executed actions are also exactly what the world model must predict the
effect of when the cloud speculates, so the same rows train the world model.

Rollouts run in one process: they need the current policy, and a round of 20 episodes
costs a few seconds next to the minutes of training. Every draw comes from generators
spawned from one ``SeedSequence`` per round, so a round is a pure function of the seed,
the round number and the policy's weights.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from spo_des.models.protocols import FloatArray, Policy
from spo_des.models.training.demonstrations import CollectConfig
from spo_des.models.training.recording import record
from spo_des.robot import World

#: Seed-stream offset of DAgger round ``i`` (round 0, the demonstrations, uses the seed).
ROUND_STREAM = 1000


@dataclass(frozen=True)
class DaggerConfig:
    """How many learner-driven rounds, how many episodes each, and the expert's share.

    ``betas[i]`` is the per-tick probability that round ``i + 1`` executes the expert
    instead of the learner; the schedule's length is the number of rounds.
    ``epochs_per_round`` is how long the policy is trained (warm-started from the
    previous round's weights) before it drives the next round.
    """

    betas: tuple[float, ...] = (0.5, 0.2, 0.0, 0.0)
    episodes_per_round: int = 20
    epochs_per_round: int = 8

    @property
    def rounds(self) -> int:
        return len(self.betas)


class Mixture:
    """DAgger's driver: each tick the expert with probability ``beta``, else the learner."""

    def __init__(self, rng: np.random.Generator, policy: Policy, beta: float) -> None:
        self.rng, self.policy, self.beta = rng, policy, beta
        self.expert_turn = False

    def draw(self) -> None:
        self.expert_turn = self.rng.random() < self.beta

    def action(self, state: FloatArray, label: FloatArray) -> FloatArray:
        return label.copy() if self.expert_turn else self.policy.act(state[None, :])[0]


def record_mixed_episode(
    world: World,
    policy: Policy,
    child: np.random.SeedSequence,
    config: CollectConfig,
    beta: float,
) -> dict[str, Any]:
    """One episode driven by the β-mixture of expert and learner, labelled by the expert.

    It is the demonstrations' loop (``recording.record``), so holds start at the same
    rate: the world model keeps seeing the arm brake from the learner's motion too.
    """
    return record(world, child, config, lambda rng: Mixture(rng, policy, beta))


def round_streams(seed: int, round_index: int, episodes: int) -> list[np.random.SeedSequence]:
    """The episode seeds of one DAgger round, disjoint from the demonstrations' scenes."""
    return list(np.random.SeedSequence([seed, ROUND_STREAM + round_index]).spawn(episodes))


def run_round(
    world: World,
    policy: Policy,
    config: CollectConfig,
    round_index: int,
    beta: float,
    episodes: int,
) -> list[dict[str, Any]]:
    """All episodes of round ``round_index`` (1-based), in order, in ``world``.

    They run one after another in the one world, not over worker processes: an episode
    on the contact-rich groceries scene depends on the episodes its world ran before
    (design.md §4.7), so splitting a round over fresh workers changes its rows (measured:
    11,103 rows against 11,110 in round 1)."""
    streams = round_streams(config.seed, round_index, episodes)
    return [record_mixed_episode(world, policy, s, config, beta) for s in streams]


def episode_successes(world: World, episodes: list[dict[str, Any]]) -> list[bool]:
    """Whether each recorded episode ended in success (its last next-state is judged)."""
    return [bool(ep["tick"]) and world.task.evaluate(ep["next_state"][-1])[0] for ep in episodes]
