"""Sweeps whose points share their scenes (design.md §6.3): streams keyed without the point."""

from __future__ import annotations

import pytest
from helpers import scenario, unit_tube

from spo_des.core.seeding import episode_streams, stream_point
from spo_des.study.episode import EpisodeKey, run_episode

#: Blocking asks for no rollout, so the degraded oracle's error never reaches it
#: (design.md §4.8): its episodes differ between points only by what the streams draw.
DOCUMENT = {
    "task": "stack_blocks",
    "control": {"rate_hz": 50, "max_steps": 6, "time_limit_s": 2},
    "network": {"uplink": "delay 20ms 5ms", "downlink": "delay 20ms 5ms"},
    "model": {"kind": "oracle", "prediction_noise": {"size": 0}},
    "drift": {"actuation_noise_rad_s": 0.01, "sensor_noise": {"object_pos_m": 0.001}},
    "strategies": {"blocking": {}},
    "replicates": 1,
    "sweep": {"model.prediction_noise.size": [0, 4]},
}
#: What an episode row says about its point rather than its episode.
POINT_COLUMNS = ("point", "point_label")


def test_the_stream_key_of_a_point_is_0_unless_points_draw_their_own():
    assert [stream_point("shared", p) for p in (0, 3)] == [0, 0]
    assert [stream_point("per_point", p) for p in (0, 3)] == [0, 3]
    with pytest.raises(ValueError, match="seeding"):
        stream_point("per_robot", 1)
    first, other = episode_streams(0, 0, 1), episode_streams(0, 1, 1)
    assert first["task_init"].random() != other["task_init"].random()


def _blocking_rows(seeding: str) -> list[dict]:
    scn = scenario({**DOCUMENT, "seeding": seeding})
    rows = []
    for point in scn.points():
        key = EpisodeKey(point.index, point.label, "blocking", "blocking", 0)
        row = run_episode(point.scenario, key, unit_tube(point.scenario)).row
        rows.append({k: v for k, v in row.items() if k not in POINT_COLUMNS})
    return rows


def test_shared_points_replay_the_same_scene_and_per_point_ones_do_not():
    """Blocking's row is the same at every point of a shared sweep, byte for byte."""
    shared = _blocking_rows("shared")
    assert shared[0] == shared[1]
    per_point = _blocking_rows("per_point")
    assert per_point[0] == shared[0]  # point 0 has the same key either way
    assert per_point[1] != per_point[0]  # another scene, other delays, other drift


def test_the_report_says_how_the_points_drew():
    from spo_des.analysis.describe import describe_seeding

    grid = {"network.rtt_ms": [40, 160]}
    assert describe_seeding("shared", grid).startswith("every point replays replicate r's")
    assert "per_point" in describe_seeding("per_point", grid)
    assert "before `seeding`" in describe_seeding(None, grid)
    zipped = {"zip": [{"task": ["stack_blocks", "insert_onto_square_peg"]}]}
    assert "each task draws its own scene" in describe_seeding("shared", zipped)
    assert "larger fleet adds" in describe_seeding("shared", {"cloud.robots": [1, 4]})
