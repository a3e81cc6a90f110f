"""The physical ε-tube: deviation in metres, the residual tube's W, and ``epsilon_base: auto``."""

import math
from typing import Any

import numpy as np
import pytest
from helpers import ROOT
from scipy.stats import chi2

from spo_des.models.calibration.residual import (
    RESIDUAL_FLOOR_SCALE,
    NominalDrift,
    calibrate_residual,
    conformal_epsilon,
)
from spo_des.robot import NO_MISMATCH, World, make_task
from spo_des.scenario import ScenarioError, parse_scenario
from spo_des.sim.deviation import BodyPositions, DeviationLog
from spo_des.study.calibrate import Calibrator

TASK = "insert_onto_square_peg"
DT_S = 0.02


@pytest.fixture(scope="module")
def world():
    task = make_task(TASK)
    world = World(task, control_dt_s=DT_S, physics_substeps=5)
    yield world
    world.close()
    task.close()


def test_displaced_ring_deviates_by_its_displacement(world):
    world.reset(np.random.default_rng(3))
    predicted = world.state()
    bodies = BodyPositions.of(world.task.components())
    assert len(bodies.objects) == 1  # the ring; pegs and base are static
    moved = predicted.copy()
    moved[bodies.objects[0]] += [0.03, -0.04, 0.0]  # a 5 cm shove in the plane
    world.set_state(moved)
    observed = world.state()  # through PyBullet and back
    log = DeviationLog()
    log.record(bodies, observed, predicted)
    log.record(bodies, predicted, predicted)
    columns = log.columns()
    assert columns["dev_obj_max_m"] == pytest.approx(0.05, abs=1e-9)
    assert columns["dev_ee_max_m"] == pytest.approx(0.0, abs=1e-9)
    # p95 of the per-action worst body over [0.05, 0.0]: linear interpolation
    assert columns["dev_p95_m"] == pytest.approx(0.05 * 0.95, abs=1e-9)


def test_no_cached_action_gives_nan():
    assert all(math.isnan(v) for v in DeviationLog().columns().values())


def _small_tube(actuation_noise_rad_s: float):
    task = make_task(TASK)
    d_s = task.d_s
    task.close()
    drift = NominalDrift(NO_MISMATCH, actuation_noise_rad_s, np.zeros(d_s))
    return calibrate_residual(
        TASK, control_dt_s=DT_S, physics_substeps=5, drift=drift, episodes=1, seed=5,
        horizon=5, variance_floor=None, max_ticks=40,
    )  # fmt: skip


def test_residual_weights_are_inverse_floored_variance_by_hand():
    tube = _small_tube(0.05)
    flat = tube.residuals.reshape(-1, tube.residuals.shape[-1])
    assert tube.residuals.shape[1] == 4  # steps 1 … K−1 of each 5-step chunk
    mean = flat.sum(axis=0) / len(flat)
    variance = ((flat - mean) ** 2).sum(axis=0) / len(flat)
    floor = make_task(TASK).variance_floor_vector() * RESIDUAL_FLOOR_SCALE
    np.testing.assert_allclose(tube.weights, 1.0 / np.maximum(variance, floor), rtol=1e-12)
    # actuation noise is what the oracle's replica cannot know: the joint velocities'
    # residual spread rises above the floor, while the drift-free ring's stays below it
    components = make_task(TASK).components()
    assert np.all(variance[components["joint_vel"]] > floor[components["joint_vel"]])
    assert np.all(variance[components["ring.pose"]] < floor[components["ring.pose"]])


def _document(**edge):
    return {
        "task": TASK,
        "control": {"rate_hz": 50, "max_steps": 20, "time_limit_s": 30},
        "network": {"uplink": "delay 10ms", "downlink": "delay 10ms"},
        "drift": {"actuation_noise_rad_s": 0.05},
        "edge": edge,
        "strategies": {"nftc": {}},
        "replicates": 1,
    }


def _auto_and_by_hand(**calibration):
    """A residual ``auto`` scenario's Tube from the Calibrator, and the same tube computed
    directly: (the Calibrator's Tube, the scenario, the residual tube)."""
    calibration = {"kind": "residual", "episodes": 1, "horizon": 5, "alpha": 0.05,
                   "hold_share": 0, **calibration}  # fmt: skip
    scn = parse_scenario(_document(epsilon_base="auto", calibration=calibration),
                         source="<test>", base_dir=ROOT)  # fmt: skip
    settled = Calibrator()(scn)
    tube = calibrate_residual(
        TASK, control_dt_s=DT_S, physics_substeps=5,
        drift=NominalDrift(NO_MISMATCH, 0.05, np.zeros(len(settled.weights))), episodes=1,
        seed=1234, horizon=5, variance_floor=None,
    )  # fmt: skip
    return settled, scn, tube


def test_auto_epsilon_is_the_chi2_quantile_of_the_effective_dimension():
    settled, scn, tube = _auto_and_by_hand()  # chi2 is the default rule
    assert scn.edge.calibration.epsilon_rule == "chi2" and scn.edge.epsilon_auto
    np.testing.assert_array_equal(settled.weights, tube.weights)
    d = float(np.sum(tube.variance * tube.weights))
    assert settled.epsilon == pytest.approx(math.sqrt(chi2.ppf(0.95, d)), rel=1e-12)
    assert scn.edge.epsilon_base == "auto"  # the scenario is never rewritten


def test_auto_epsilon_needs_the_residual_tube():
    with pytest.raises(ScenarioError, match=r"epsilon_base.*calibration.kind: residual"):
        parse_scenario(_document(epsilon_base="auto"), source="<test>", base_dir=ROOT)


def test_the_conformal_epsilon_is_the_ranked_calibration_error():
    """n = 9 errors, α = 0.2: rank ⌈10 · 0.8⌉ = 8, the 8th smallest; α small: the largest."""
    errors = np.array([5.0, 1.0, 9.0, 3.0, 7.0, 2.0, 8.0, 4.0, 6.0])
    assert conformal_epsilon(errors, 0.2) == 8.0
    assert conformal_epsilon(errors, 0.01) == 9.0
    assert conformal_epsilon(errors, 0.5) == 5.0


def test_auto_epsilon_by_the_conformal_rule_reads_the_calibration_chunks_errors():
    settled, _, tube = _auto_and_by_hand(epsilon_rule="conformal")
    np.testing.assert_array_equal(settled.weights, tube.weights)
    errors = np.sort(tube.errors())
    rank = math.ceil((errors.size + 1) * 0.95)
    assert settled.epsilon == errors[min(rank, errors.size) - 1]
    # About 95% of the calibration errors lie inside it, whatever their distribution.
    assert np.mean(errors <= settled.epsilon) >= 0.95


def test_the_hold_watch_keeps_the_chi2_radius_when_the_chunks_take_the_conformal_one():
    """The watch compares two observations of a world at rest (design.md §5.7): its
    radius is the tube's χ² ε under either rule, unless the scenario sets one."""
    calibration = {"kind": "residual", "episodes": 1, "horizon": 5, "alpha": 0.05,
                   "hold_share": 0}  # fmt: skip
    calibrator = Calibrator()

    def settled(rule: str, **edge: Any) -> Any:
        document = _document(epsilon_base="auto", hold_watch=True,
                             calibration={**calibration, "epsilon_rule": rule}, **edge)  # fmt: skip
        return calibrator(parse_scenario(document, source="<test>", base_dir=ROOT))

    chi2_tube, conformal_tube = settled("chi2"), settled("conformal")
    assert chi2_tube.watch_epsilon == chi2_tube.epsilon  # the tube's own ε, the χ² one
    assert conformal_tube.epsilon != chi2_tube.epsilon
    assert conformal_tube.watch_epsilon == chi2_tube.epsilon
    assert settled("conformal", hold_watch_epsilon=3.0).watch_epsilon == 3.0


def test_the_epsilon_rule_is_checked():
    calibration = {"kind": "residual", "epsilon_rule": "gaussian"}
    with pytest.raises(ScenarioError, match=r"epsilon_rule.*chi2.*conformal"):
        parse_scenario(_document(epsilon_base="auto", calibration=calibration),
                       source="<test>", base_dir=ROOT)  # fmt: skip
