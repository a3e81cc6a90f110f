"""Detection of pushes (design.md §5.6): a miss within the window, each push counted once."""

from __future__ import annotations

import math

import numpy as np
from helpers import run, scenario

from spo_des.sim.detection import DETECTION_WINDOW_TICKS, MOVED_M, DetectionLog


def _log(pushes: list[int], checks: dict[int, str], last_tick: int) -> DetectionLog:
    """Replay ticks 0 … last_tick: at each, the check (``hit``, ``miss`` or none), then pushes."""
    log = DetectionLog()
    for tick in range(last_tick + 1):
        outcome = checks.get(tick)
        log.checked(tick, verified=outcome is not None, miss=outcome == "miss")
        if tick in pushes:
            log.pushed(tick)
    return log


def test_a_push_missed_twice_is_detected_once():
    log = _log([10], {10: "miss", 11: "hit", 12: "miss", 13: "miss"}, 20)
    # the miss at tick 10 came before the push: only ticks 11-13 are its window
    assert log.columns() == {
        "pushes_applied": 1,
        "pushes_verified": 1,
        "pushes_detected": 1,
        "detect_ticks_mean": 2.0,
        "hold_alarms": 0,
        "pushes_moved": 0,  # no replay ran: what it moved is unknown
        "pushes_moved_detected": 0,
    }


def test_windows_count_hits_holds_and_late_misses_apart():
    checks = {
        11: "hit", 12: "hit", 13: "hit", 14: "miss",  # push 10: checked, missed too late
        31: "miss",  # detects push 30; push 31's window starts at 32 and sees no check
        # push 50: the robot holds through its window, nothing is checked
    }  # fmt: skip
    log = _log([10, 30, 31, 50], checks, 60)
    columns = log.columns()
    assert DETECTION_WINDOW_TICKS == 3
    assert columns == {
        "pushes_applied": 4,
        "pushes_verified": 2,  # 10 (hits) and 30 (its miss); 31 and 50 saw no check
        "pushes_detected": 1,
        "detect_ticks_mean": 1.0,
        "hold_alarms": 0,
        "pushes_moved": 0,
        "pushes_moved_detected": 0,
    }


def test_pushes_that_moved_something_are_counted_with_their_detection():
    log = _log([10, 30, 50], {11: "miss"}, 60)
    log.moved(10, 0.012)  # detected at tick 11, moved 12 mm
    log.moved(30, 0.004)  # under MOVED_M: moved nothing a tube is asked to see
    log.moved(50, 0.020)  # moved 2 cm, not detected
    columns = log.columns()
    assert MOVED_M == 0.005
    assert (columns["pushes_moved"], columns["pushes_moved_detected"]) == (2, 1)


def test_one_miss_detects_every_push_open_in_its_window():
    log = _log([5, 6], {8: "miss"}, 12)
    assert log.columns()["pushes_detected"] == 2
    assert log.columns()["detect_ticks_mean"] == 2.5  # (8 − 5 + 8 − 6) / 2; idempotent


def test_an_episode_without_pushes_has_nan_latency():
    columns = DetectionLog().columns()
    assert columns["pushes_applied"] == columns["pushes_detected"] == 0
    assert math.isnan(columns["detect_ticks_mean"])


def _document(impulse_ns: float):
    return {
        "task": "insert_onto_square_peg",
        "control": {"rate_hz": 50, "max_steps": 60, "time_limit_s": 4},
        "network": {"uplink": "delay 10ms", "downlink": "delay 10ms"},
        "events": [
            {"at_s": 0.62, "kind": "push", "target": "arm", "impulse_ns": [impulse_ns, 0, 0]}
        ],
        "edge": {"epsilon_base": 1.0},
        "strategies": {"nftc": {"k": 10}},
        "replicates": 1,
    }


def test_an_episode_counts_its_push_as_the_trace_shows_it():
    result = run(scenario(_document(2.0)), "nftc")
    row, ticks = result.row, result.ticks.to_pandas()
    push_tick = 31  # at 0.62 s, mid-chunk, applied at the end of tick 31 (Δt = 20 ms)
    window = ticks[(ticks["tick"] > push_tick) & (ticks["tick"] <= push_tick + 3)]
    misses = window[window["miss"]]
    assert row["pushes_applied"] == 1
    assert row["pushes_verified"] == int(np.isfinite(window["e_t"]).any())
    assert row["pushes_detected"] == 1 == int(len(misses) > 0)
    assert row["detect_ticks_mean"] == misses["tick"].iloc[0] - push_tick


def _held_push(hold_watch: bool) -> dict:
    """nftc on a link too slow to answer before the push: the robot holds at rest, and
    a push on the ring at 0.5 s lands in the hold."""
    return {
        "task": "insert_onto_square_peg",
        "control": {"rate_hz": 50, "max_steps": 60, "time_limit_s": 1.5},
        "network": {"uplink": "delay 500ms", "downlink": "delay 500ms"},
        "events": [{"at_s": 0.5, "kind": "push", "target": "ring", "impulse_ns": [0.04, 0, 0]}],
        "edge": {"epsilon_base": 20, "hold_watch": hold_watch, "hold_watch_epsilon": 0.5},
        "strategies": {"nftc": {"k": 10}},
        "replicates": 1,
    }


def test_the_hold_watch_catches_a_push_during_a_hold_and_asks_again_at_once():
    from spo_des.study.calibrate import Calibrator

    rows, ticks = {}, {}
    for watch in (False, True):
        scn = scenario(_held_push(watch))
        result = run(scn, "nftc", tube=Calibrator()(scn))
        rows[watch], ticks[watch] = result.row, result.ticks.to_pandas()
    push_tick = 25  # applied at the end of tick 25 (0.5 s), while the robot holds
    for watch in (False, True):
        assert not ticks[watch]["executed"].iloc[: push_tick + 2].any()  # held throughout
        assert rows[watch]["pushes_applied"] == 1
    # unwatched, nothing is checked during the hold: the push goes unseen
    assert rows[False]["pushes_detected"] == 0 and rows[False]["hold_alarms"] == 0
    # watched: the first tick that shows the push raises the alarm, and that very tick
    # sends a fresh request from what it observes (the one in flight is abandoned)
    assert rows[True]["pushes_detected"] == 1 and rows[True]["detect_ticks_mean"] == 1.0
    assert rows[True]["hold_alarms"] >= 1
    sent = ticks[True].set_index("tick")["request_sent"]
    assert sent[push_tick + 1] and not ticks[False].set_index("tick")["request_sent"][push_tick + 1]
    assert rows[True]["pred_stale"] > rows[False]["pred_stale"]  # the abandoned reply


def test_a_second_push_while_the_first_ones_object_slides_is_detected_without_a_new_alarm():
    """After an alarm the watch follows the sliding ring (design.md §5.7); a second push
    two ticks after the first lands while it slides, and the watch's next check, which
    misses, detects it too: one alarm, both pushes detected at latency 1."""
    from spo_des.study.calibrate import Calibrator

    document = _held_push(True)
    first = document["events"][0]
    document["events"] = [first, {**first, "at_s": 0.54, "impulse_ns": [0, 0.04, 0]}]
    scn = scenario(document)
    result = run(scn, "nftc", tube=Calibrator()(scn))
    row = result.row
    assert row["pushes_applied"] == 2
    assert row["pushes_detected"] == 2 and row["detect_ticks_mean"] == 1.0
    sent = result.ticks.to_pandas().set_index("tick")["request_sent"]
    assert sent[26] and not sent[28]  # the first push's alarm asked again; the second did not


def test_a_push_on_the_tick_that_empties_the_cache_is_caught_within_the_window():
    """The watch takes its reference after one held tick (design.md §5.7), so a push
    landing as the robot runs its last cached action is checked by the third tick."""
    from spo_des.study.calibrate import Calibrator

    document = _held_push(True)
    document["control"]["time_limit_s"] = 3.0
    document["events"] = []
    scn = scenario(document)
    tube = Calibrator()(scn)
    executed = run(scn, "nftc", tube=tube).ticks.to_pandas()["executed"].to_numpy()
    last = int(np.flatnonzero(executed[:-1] & ~executed[1:])[0])  # the first chunk's end
    assert executed[last] and not executed[last + 1 : last + 4].any()
    push = {"at_s": last * 0.02, "kind": "push", "target": "ring", "impulse_ns": [0.04, 0, 0]}
    document["events"] = [push]
    row = run(scenario(document), "nftc", tube=tube).row
    assert row["pushes_applied"] == 1 and row["pushes_detected"] == 1
    assert row["detect_ticks_mean"] <= DETECTION_WINDOW_TICKS


def test_the_hold_watch_reads_the_residual_tubes_nominal_w():
    """A residual tube has rows for chunks that start from a hold (design.md §3.10); the
    hold watch uses its nominal W, in the tube's own auto ε, and still catches the push."""
    from spo_des.study.calibrate import Calibrator

    document = _held_push(True)
    document["edge"] = {
        "epsilon_base": "auto", "hold_watch": True,
        "calibration": {"kind": "residual", "episodes": 1, "horizon": 4},
    }  # fmt: skip
    scn = scenario(document)
    row = run(scn, "nftc", tube=Calibrator()(scn)).row
    assert row["pushes_applied"] == 1 and row["pushes_detected"] == 1
    assert row["hold_alarms"] >= 1


def test_a_held_world_that_nothing_pushes_raises_no_alarm():
    """Sensor noise and the servo's creep stay inside the tube around the last
    observation: the paper's drift, a 1.5 s hold, no push."""
    from spo_des.study.calibrate import Calibrator

    document = _held_push(True)
    document["events"] = []
    document["drift"] = {
        "actuation_noise_rad_s": 0.01,
        "sensor_noise": {"joint_pos_rad": 0.0005, "joint_vel_rad_s": 0.002,
                         "object_pos_m": 0.001},
    }  # fmt: skip
    scn = scenario(document)
    row = run(scn, "nftc", tube=Calibrator()(scn)).row
    assert row["hold_alarms"] == 0


def test_the_report_table_sums_pushes_and_weights_latency_by_detections():
    import pandas as pd

    from spo_des.analysis.detection import detection_table

    episodes = pd.DataFrame({
        "point": [0, 0, 0], "strategy": ["spo", "spo", "nftc"],
        "pushes_applied": [4, 2, 3], "pushes_verified": [3, 2, 0],
        "pushes_detected": [3, 1, 0], "detect_ticks_mean": [1.0, 3.0, math.nan],
    })  # fmt: skip
    table = detection_table(episodes, ["spo", "nftc"], [0]).set_index("strategy")
    assert table.loc["spo", ["applied", "verified", "detected"]].tolist() == [6, 5, 4]
    assert table.loc["spo", "detected_share"] == 4 / 6
    assert table.loc["spo", "of_verified_share"] == 4 / 5
    assert table.loc["spo", "detect_ticks_mean"] == (3 * 1.0 + 1 * 3.0) / 4
    assert table.loc["nftc", "detected"] == 0
    assert math.isnan(table.loc["nftc", "detect_ticks_mean"])


def test_a_run_folder_from_before_the_detection_columns_still_reports() -> None:
    """Results written before ``pushes_applied`` existed have no pushes to report."""
    import pandas as pd

    from spo_des.analysis.detection import has_pushes

    older = pd.DataFrame({"strategy": ["spo"], "success": [True]})
    assert not has_pushes(older)
    assert has_pushes(older.assign(pushes_applied=[2]))
    assert not has_pushes(older.assign(pushes_applied=[0]))
