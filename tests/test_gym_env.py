"""The Gymnasium view: check_env for every task, the five-tuple, sub-goal rewards."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from spo_des.robot import TASKS, make_env


@pytest.mark.parametrize("name", sorted(TASKS))
def test_check_env_passes(name: str) -> None:
    env = make_env(name)
    with warnings.catch_warnings():
        # The action box is in rad/s (the servo's units), not normalised to [-1, 1].
        warnings.filterwarnings("ignore", message=".*symmetric and normalized space.*")
        warnings.filterwarnings("ignore", message=".*alternative render modes.*")
        check_env(env)
    assert isinstance(env, gym.Env)
    assert env.observation_space.shape == (env.task.d_s,)
    assert env.action_space.shape == (8,)
    assert np.all(np.isfinite(env.observation_space.low))
    assert np.all(np.isfinite(env.observation_space.high))
    env.close()


def test_observation_is_the_state_and_reset_is_seeded() -> None:
    env = make_env("insert_onto_square_peg")
    obs, info = env.reset(seed=7)
    assert np.array_equal(obs, env.world.state())
    assert info == {"success": False, "subgoals_done": 0}
    again, _ = env.reset(seed=7)
    other, _ = env.reset(seed=8)
    assert np.array_equal(obs, again)
    assert not np.array_equal(obs, other)
    env.close()


def test_expert_episode_earns_one_reward_per_subgoal() -> None:
    env = make_env("stack_blocks")
    obs, _ = env.reset(seed=0)
    rewards = []
    for _ in range(400):
        action = env.task.expert(obs[None, :])[0].astype(np.float32)
        obs, reward, terminated, truncated, info = env.step(action)
        rewards.append(float(reward))
        assert truncated is False
        if terminated:
            break
    assert terminated and info["success"] is True and info["subgoals_done"] == 3
    assert sum(rewards) == 3.0
    assert set(rewards) <= {-1.0, 0.0, 1.0}
    env.close()


def test_rgb_array_render_has_the_requested_size() -> None:
    env = make_env("stack_blocks", render_mode="rgb_array", render_size=(64, 48))
    env.reset(seed=0)
    frame = env.render()
    assert frame is not None and frame.shape == (48, 64, 3) and frame.dtype == np.uint8
    env.close()
    with pytest.raises(ValueError, match="render_mode 'human'"):
        make_env("stack_blocks", render_mode="human")
