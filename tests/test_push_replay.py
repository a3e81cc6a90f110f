"""What a push moved (design.md §5.6): its window replayed with and without it, in a world
of its own, while the edge's world runs on untouched."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import run, scenario, table_rows, unit_tube

import spo_des.study.episode as episode
from spo_des.robot import World, make_task
from spo_des.robot.counterfactual import PushReplay
from spo_des.sim.deviation import BodyPositions


@pytest.fixture(scope="module")
def replay() -> PushReplay:
    task = make_task("insert_onto_square_peg")
    world = World(task, control_dt_s=0.02, physics_substeps=5)
    yield PushReplay(world, BodyPositions.of(task.components()).index)
    world.close()


def _resting(replay: PushReplay) -> tuple[np.ndarray, list[np.ndarray]]:
    """A scene at rest on the table and three ticks of holding it."""
    world = replay.world
    world.restore_clean()
    world.reset(np.random.default_rng(3))
    state = world.state().copy()
    hold = np.zeros(8)
    hold[7] = 1.0  # gripper open
    return state, [hold] * 3


def test_a_push_of_nothing_moved_nothing_exactly(replay) -> None:
    state, actions = _resting(replay)
    assert replay.effect_m(state, "ring", (0.0, 0.0, 0.0), actions) == 0.0


def test_a_push_on_a_free_ring_moves_it_by_about_its_speed_times_the_window(replay) -> None:
    state, actions = _resting(replay)
    mass = 0.08  # the ring's, kg (insert_onto_square_peg)
    impulse = 0.04  # N·s: 0.5 m/s
    moved = replay.effect_m(state, "ring", (impulse, 0.0, 0.0), actions)
    # at most the free flight over three ticks; friction on the table takes some of it
    assert 0.005 < moved <= impulse / mass * 3 * 0.02
    # and the replay is a pure function of its inputs
    assert replay.effect_m(state, "ring", (impulse, 0.0, 0.0), actions) == moved


def _pushed_document() -> dict:
    return {
        "task": "insert_onto_square_peg",
        "control": {"rate_hz": 50, "max_steps": 60, "time_limit_s": 2},
        "network": {"uplink": "delay 10ms", "downlink": "delay 10ms"},
        "events": [
            {"at_s": 0.3, "kind": "push", "target": "ring", "impulse_ns": [0.04, 0, 0]},
            {"at_s": 0.9, "kind": "push", "target": "ring", "impulse_ns": [0.0, 0, 0]},
        ],
        "edge": {"epsilon_base": 1.0},
        "strategies": {"nftc": {"k": 10}},
        "replicates": 1,
    }


def test_the_replay_counts_the_push_that_moved_and_leaves_the_episode_as_it_was(
    monkeypatch,
) -> None:
    scn = scenario(_pushed_document())
    measured = run(scn, "nftc")
    assert measured.row["pushes_applied"] == 2
    assert measured.row["pushes_moved"] == 1  # the 0.04 N·s push, not the empty one
    assert measured.row["pushes_moved_detected"] <= measured.row["pushes_detected"]
    monkeypatch.setattr(episode, "_push_replay", lambda *args: None)  # no replay at all
    unmeasured = run(scn, "nftc")
    assert unmeasured.row["pushes_moved"] == 0
    assert table_rows(unmeasured.ticks) == table_rows(measured.ticks)
    columns = set(measured.row) - {"pushes_moved", "pushes_moved_detected"}
    assert {c: unmeasured.row[c] for c in columns} == pytest.approx(
        {c: measured.row[c] for c in columns}, nan_ok=True
    )


def test_the_replay_gives_what_the_push_really_moved_against_the_same_episode_unpushed(
    monkeypatch,
) -> None:
    """A push during a hold, and the same episode with a push of nothing: the actions in
    the window are the same holds, so the two edge worlds' difference is the push's true
    effect, contact history included; the replay, which has none, must find the same."""
    from spo_des.study.resources import EpisodeResources
    from spo_des.tools.replay import RecordingWorld

    effects: list[float] = []
    measure = PushReplay.effect_m

    def recorded(self, *args):  # the real replay, its result kept
        effects.append(measure(self, *args))
        return effects[-1]

    monkeypatch.setattr(PushReplay, "effect_m", recorded)
    kept = {}
    for impulse in (0.04, 0.0):
        document = _pushed_document()
        document["network"] = {"uplink": "delay 500ms", "downlink": "delay 500ms"}
        document["events"] = [
            {"at_s": 0.5, "kind": "push", "target": "ring", "impulse_ns": [impulse, 0, 0]}
        ]
        with EpisodeResources(edge_world_type=RecordingWorld) as resources:
            scn = scenario(document)
            run_result = episode.run_episode(scn, _key(), unit_tube(scn), resources)
            kept[impulse] = np.array(resources.edge_world(scn).states)
        assert not run_result.ticks.column("executed").to_pylist()[25]  # held at the push
    push_tick = 25  # applied at the end of tick 25: states[26 … 28] follow steps 25 … 27
    positions = BodyPositions.of(make_task("insert_onto_square_peg").components()).index
    pushed, unpushed = kept[0.04][:, positions], kept[0.0][:, positions]
    np.testing.assert_array_equal(pushed[: push_tick + 1], unpushed[: push_tick + 1])
    window = slice(push_tick + 1, push_tick + 4)
    true_moved = float(np.linalg.norm(pushed[window] - unpushed[window], axis=-1).max())
    assert true_moved > 0.005
    assert effects[0] == pytest.approx(true_moved, abs=1e-5)
    assert effects[1] == 0.0


def _key():
    from spo_des.study.episode import EpisodeKey

    return EpisodeKey(0, "", "nftc", "nftc", 0)
