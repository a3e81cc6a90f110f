"""The rest anchor (design.md §3.11): a chunk asked for by a robot at rest starts there."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import ROOT

from spo_des.scenario import load_scenario
from spo_des.study.calibrate import Calibrator
from spo_des.study.episode import EpisodeKey, run_episode

#: paper_oracle's stack_blocks, no drift, the residual tube: replicate 0 once carried the
#: block to a state where the replica's first step from every observation spun the block
#: (a livelock: every chunk's first entry missed, design.md §3.11). The replica now starts
#: from no stale contact and the hold holds position (issue 24), so the oracle needs no
#: anchor there; the anchor stays for learned models, whose first step is their own error.
STACK_NOMINAL = [
    "sweep=null",
    "task=stack_blocks",
    "drift={}",
    "strategies={spo: {k_min: 2, k_max: 10, beta: 1}}",
    "edge.calibration.kind=residual",
    "edge.epsilon_base=auto",
    "control.time_limit_s=30",
]


def _episode(after: int, calibrator: Calibrator) -> dict:
    overrides = [*STACK_NOMINAL, f"edge.rest_anchor_after={after}"]
    point = load_scenario(ROOT / "scenarios" / "paper_oracle.yaml", overrides).points()[0]
    tube = calibrator(point.scenario)
    result = run_episode(point.scenario, EpisodeKey(0, "", "spo", "spo", 0), tube)
    return result.row


@pytest.fixture(scope="module")
def episodes() -> dict[bool, dict]:
    calibrator = Calibrator()  # one tube for both: the anchor is no calibration setting
    return {after > 0: _episode(after, calibrator) for after in (0, 1)}


def test_without_the_anchor_the_former_livelock_succeeds_and_its_checks_pass(episodes) -> None:
    off = episodes[False]
    assert off["success"] and off["end_reason"] == "success"
    assert off["hits"] / (off["hits"] + off["misses"]) >= 0.99  # was a miss at most checks


def test_with_the_anchor_the_same_episode_succeeds_and_its_checks_pass(episodes) -> None:
    on = episodes[True]
    assert on["success"]
    assert on["hits"] / (on["hits"] + on["misses"]) >= 0.99
    assert np.isfinite(on["e_max"])


def test_the_anchor_is_on_by_default_under_the_residual_tube_and_off_under_the_state_tube():
    from spo_des.scenario import parse_scenario

    document = {
        "task": "stack_blocks",
        "network": {"rtt_ms": 20},
        "strategies": {"spo": {}},
        "sweep": {"edge.calibration.kind": ["state", "residual"]},
    }
    points = parse_scenario(document, source="<test>", base_dir=ROOT).points()
    assert [p.scenario.edge.anchor_after for p in points] == [0, 2]
    document["edge"] = {"rest_anchor_after": 0}
    points = parse_scenario(document, source="<test>", base_dir=ROOT).points()
    assert [p.scenario.edge.anchor_after for p in points] == [0, 0]  # as the file says
