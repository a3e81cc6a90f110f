"""Calibrating the residual tube on chunks that start from a hold (design.md §3.10)."""

import numpy as np
import pytest
from helpers import ROOT, run

from spo_des.models.calibration.hold_starts import HoldStarts
from spo_des.models.calibration.residual import NominalDrift, calibrate_residual, conformal_epsilon
from spo_des.robot import NO_MISMATCH, make_task
from spo_des.scenario import ScenarioError, parse_scenario
from spo_des.sim.safe_stop import SafeStop
from spo_des.sim.verifier import TubeWeights, Verifier
from spo_des.study.calibrate import Calibrator

TASK = "insert_onto_square_peg"
DT_S = 0.02


def _zero_velocity(task):
    parts = task.components()
    return SafeStop("zero_velocity", joint_vel=parts["joint_vel"], gripper_cmd=parts["gripper_cmd"],
                    dt_s=DT_S, accel_rad_s2=[1.0] * 7, jerk_rad_s3=[1.0] * 7)  # fmt: skip


def _tube(ticks: tuple[int, int], share: float = 0.5):
    task = make_task(TASK)
    d_s = task.d_s
    task.close()
    return calibrate_residual(
        TASK, control_dt_s=DT_S, physics_substeps=5,
        drift=NominalDrift(NO_MISMATCH, 0.0, np.zeros(d_s)), episodes=1, seed=5, horizon=5,
        variance_floor=None, max_ticks=60, holds=HoldStarts(share, ticks, _zero_velocity),
    )  # fmt: skip


def test_a_share_of_the_calibration_chunks_starts_from_a_hold():
    one, six = _tube((1, 1)), _tube((6, 6))
    for tube in (one, six):
        assert tube.residuals.shape[1:] == (4, 67)  # nominal: k = 1 … 4 of 5-step chunks
        assert tube.hold_residuals.shape[1:] == (5, 67)  # from a hold: k = 0 … 4
        assert len(tube.residuals) > 0 and len(tube.hold_residuals) > 0
    # 60 ticks: 5 nominal and 6 hold-start chunks of 5 steps after 1 hold tick each; with
    # 6 hold ticks the same draws give fewer chunks
    assert (len(one.residuals), len(one.hold_residuals)) == (5, 6)
    assert (len(six.residuals), len(six.hold_residuals)) == (4, 4)
    # The cloud's drift-free replica starts the rollout with the same one-tick hold: after
    # one tick held its ŝ_1 is the edge's state; after six the arm has crept under gravity
    # for five ticks the chunk did not predict.
    joint_pos = make_task(TASK).components()["joint_pos"]
    assert np.abs(one.hold_residuals[:, 0]).max() < 1e-12
    assert np.abs(six.hold_residuals[:, 0, joint_pos]).max() > 1e-5


def test_hold_start_weights_are_per_position_and_bit_identical_twice():
    first, second = _tube((2, 9)), _tube((2, 9))
    np.testing.assert_array_equal(first.weights, second.weights)
    np.testing.assert_array_equal(first.hold_weights, second.hold_weights)
    np.testing.assert_array_equal(first.hold_rows("chi2", 0.05), second.hold_rows("chi2", 0.05))
    variance = first.hold_residuals.var(axis=0)
    assert first.hold_weights.shape == (5, 67)
    np.testing.assert_allclose(first.hold_weights, 1.0 / np.maximum(variance, first.floor))


def test_hold_rows_are_scaled_to_the_nominal_epsilon_and_never_tighter():
    """Scaled by (ε/ε_k)², each position's conformal ε under its row is the nominal ε;
    the rows are then capped at the nominal W, component by component."""
    tube = _tube((2, 9))
    epsilon = tube.epsilon("conformal", 0.05)
    scale = (epsilon / tube.hold_epsilons("conformal", 0.05)) ** 2
    scaled = tube.hold_weights * scale[:, None]
    for k in range(scaled.shape[0]):
        at_k = tube.hold_residuals[:, k]
        errors = np.sqrt((at_k * at_k) @ scaled[k])
        assert conformal_epsilon(errors, 0.05) == pytest.approx(epsilon, rel=1e-12)
    rows = tube.hold_rows("conformal", 0.05)
    np.testing.assert_array_equal(rows, np.minimum(scaled, tube.weights))
    assert np.any(rows < tube.weights)  # the hold's own spread does widen some components


def test_the_verifier_weighs_checks_after_a_hold_by_their_position():
    nominal, rows = np.array([1.0, 1.0]), np.array([[4.0, 0.0], [0.0, 9.0]])
    verifier = Verifier(TubeWeights(nominal, rows), 2.5, {"a": slice(0, 1), "b": slice(1, 2)})
    state, predicted = np.array([1.0, 1.0]), np.zeros(2)
    assert verifier.error(state, predicted) == pytest.approx(np.sqrt(2.0))
    assert verifier.error(state, predicted, 0) == pytest.approx(2.0)
    assert verifier.error(state, predicted, 1) == pytest.approx(3.0)
    assert verifier.error(state, predicted, 7) == pytest.approx(3.0)  # past the rows: the last
    assert verifier.worst_component(state, predicted, 0) == "a"
    assert verifier.worst_component(state, predicted, 1) == "b"
    plain = Verifier(nominal, 2.5, {"a": slice(0, 1)})
    assert plain.error(state, predicted, 0) == plain.error(state, predicted)


def _document(calibration=None, **extra):
    return {
        "task": TASK,
        "control": {"rate_hz": 50, "max_steps": 40, "time_limit_s": 30},
        "network": {"uplink": "delay 30ms", "downlink": "delay 30ms"},
        "edge": {
            "epsilon_base": 1.0,
            **({} if calibration is None else {"calibration": calibration}),
        },
        "strategies": {"spo": {"k_min": 3, "k_max": 5}},
        "replicates": 1,
        **extra,
    }


def test_a_spo_episode_verifies_a_chunk_after_a_hold_with_the_hold_rows():
    """spo requests every chunk from a hold: rows that no state can pass make every
    check miss, while the same nominal weights alone let every check pass. A 1 mm object
    tracker keeps every observation off the prediction: a held world at rest is now
    predicted exactly (issue 24), and e = 0 passes any weights."""
    noisy = {"drift": {"sensor_noise": {"object_pos_m": 0.001}}}
    scn = parse_scenario(_document(**noisy), source="<test>", base_dir=ROOT)
    d_s = make_task(TASK).d_s
    open_tube = np.full(d_s, 1e-12)
    closed_after_hold = TubeWeights(open_tube, np.full((5, d_s), 1e12))
    passing = run(scn, "spo", weights=open_tube).ticks.to_pandas()
    failing = run(scn, "spo", weights=closed_after_hold).ticks.to_pandas()
    assert passing["e_t"].notna().sum() > 0 and not passing["miss"].any()
    checked = failing[failing["e_t"].notna()]
    assert len(checked) > 0 and checked["miss"].all()
    assert not failing["executed"].any()


def test_the_calibrator_returns_hold_rows_only_with_a_hold_share():
    calibration = {"kind": "residual", "episodes": 1, "horizon": 5, "alpha": 0.05}
    with_holds = parse_scenario(
        _document({**calibration, "hold_ticks_min": 2, "hold_ticks_max": 4}),
        source="<test>", base_dir=ROOT,
    )  # fmt: skip
    without = parse_scenario(_document({**calibration, "hold_share": 0}), source="<test>",
                             base_dir=ROOT)  # fmt: skip
    tube = Calibrator()(with_holds).weights
    assert isinstance(tube, TubeWeights) and tube.after_hold.shape == (5, len(tube.nominal))
    plain = Calibrator()(without).weights
    assert isinstance(plain, np.ndarray)


@pytest.mark.parametrize(
    ("calibration", "match"),
    [
        ({"hold_ticks_min": 5, "hold_ticks_max": 4}, r"hold_ticks_max.*at least hold_ticks_min"),
        ({"hold_share": 0.95}, r"hold_share"),
        ({"hold_ticks_min": 0}, r"hold_ticks_min"),
    ],
)
def test_hold_start_fields_are_checked(calibration, match):
    with pytest.raises(ScenarioError, match=match):
        parse_scenario(_document({"kind": "residual", **calibration}), source="<test>",
                       base_dir=ROOT)  # fmt: skip


def test_a_position_whose_hold_checks_were_all_exact_keeps_the_nominal_row():
    """The oracle's replica starts a rollout from the edge's own held state, so the first
    check after a hold can have e = 0 in every calibration chunk: its ε_k is 0 and its row
    is the nominal W (the cap), never NaN."""
    from spo_des.models.calibration.residual import ResidualCalibration

    rng = np.random.default_rng(0)
    residuals = rng.normal(size=(40, 3, 4))
    hold_residuals = rng.normal(size=(20, 2, 4))
    hold_residuals[:, 0] = 0.0  # position 0 after a hold: exactly predicted
    variance = residuals.reshape(-1, 4).var(axis=0)
    hold_variance = np.maximum(hold_residuals.var(axis=0), 1e-6)
    tube = ResidualCalibration(
        residuals=residuals, variance=variance, floor=1e-6, weights=1.0 / variance,
        hold_residuals=hold_residuals, hold_variance=hold_variance,
        hold_weights=1.0 / hold_variance,
    )  # fmt: skip
    for rule in ("conformal", "chi2"):
        rows = tube.hold_rows(rule, 0.05)
        assert np.isfinite(rows).all()
        np.testing.assert_array_equal(rows[0], tube.weights)
        assert np.all(rows[1] <= tube.weights)
