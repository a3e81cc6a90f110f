"""ε-tubes settled once, before any episode is planned (design.md §3.4, §5.7).

A :class:`Calibrator` gives each sweep point its :class:`~spo_des.sim.verifier.Tube`: the
weights W, ε and the hold watch's radius, together. W is calibrated once per distinct
(task, control, calibration settings): on the expert's states (``calibration.kind:
state``), on the cloud models' own prediction residuals (``residual``), or read from a
learned checkpoint. ε is the scenario's number, the task's default when it names none,
or with ``epsilon_base: auto`` the residual tube's (``calibration.epsilon_rule``). The
hold watch's radius is ``hold_watch_epsilon`` when set, else the tube's χ² ε under
``auto`` whatever the rule (the watch compares two observations of a world at rest, not
a prediction with the world), else ε. Episodes only read these numbers.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from spo_des.sim.verifier import Tube, TubeWeights

if TYPE_CHECKING:
    from spo_des.scenario.scenario import Scenario

Weights = np.ndarray | TubeWeights
#: With ``epsilon_base: auto``: the calibrated ε and the tube's χ² ε (the watch's).
AutoEpsilon = tuple[float, float]


class Calibrator:
    """``calibrator(scenario)`` is the sweep point's Tube; each distinct calibration runs
    once per Calibrator (one per run)."""

    def __init__(self) -> None:
        self._cache: dict[tuple[Any, ...], tuple[Weights, AutoEpsilon | None]] = {}

    def __call__(self, scenario: Scenario) -> Tube:
        key = _calibration_key(scenario)
        if key not in self._cache:
            self._cache[key] = _calibrate(scenario)
        weights, auto = self._cache[key]
        return settle(scenario, weights, auto)


def settle(scenario: Scenario, weights: Weights, auto: AutoEpsilon | None = None) -> Tube:
    """The Tube of ``scenario`` around ``weights``; ``auto`` (the calibrated ε and the χ² ε)
    is needed only by ``epsilon_base: auto``."""
    edge = scenario.edge
    if isinstance(edge.epsilon_base, float):
        epsilon = watch = edge.epsilon_base
    elif edge.epsilon_base is None:
        from spo_des.robot import TASKS

        epsilon = watch = TASKS[scenario.task].epsilon_default
    elif auto is None:
        raise ValueError("epsilon_base: auto needs the residual tube's ε (a Calibrator)")
    else:
        epsilon, watch = auto
    if edge.hold_watch_epsilon is not None:
        watch = edge.hold_watch_epsilon
    return Tube(weights, float(epsilon), float(watch))


def _calibrate(scenario: Scenario) -> tuple[Weights, AutoEpsilon | None]:
    """W, and under the residual tube the ε its rule reads and its χ² ε."""
    cal = scenario.edge.calibration
    if cal.kind == "residual":
        return _residual_tube(scenario)
    if scenario.model.kind == "learned":
        # A learned model's tube is calibrated on its own training data (design.md §3.4),
        # stored in the checkpoint by `spo-des train`.
        from spo_des.models.runtime.learned import load_calibration

        assert scenario.model.checkpoint is not None  # the scenario reader requires it
        return load_calibration(scenario.model.checkpoint, cal.variance_floor), None
    return _state_tube(scenario), None


def _calibration_key(scenario: Scenario) -> tuple[Any, ...]:
    control, cal, drift = scenario.control, scenario.edge.calibration, scenario.drift
    residual: tuple[Any, ...] = (cal.kind, cal.alpha, cal.horizon, cal.epsilon_rule)
    if cal.kind == "residual":  # the nominal drift the residuals are measured under
        residual += (drift.friction_scale, drift.mass_scale, drift.actuation_noise_rad_s,
                     drift.sensor_noise)  # fmt: skip
        # and the chunks that start from a hold, held with the scenario's SafeStop (§3.10)
        residual += (cal.hold_share, cal.hold_ticks_min, cal.hold_ticks_max,
                     scenario.edge.safe_stop, scenario.edge.safe_stop_limits)  # fmt: skip
    return (
        scenario.task,
        control.rate_hz,
        scenario.physics,
        cal.episodes,
        cal.seed,
        cal.variance_floor,
        scenario.model.kind,
        str(scenario.model.checkpoint or ""),
        *residual,
    )


def _state_tube(scenario: Scenario) -> np.ndarray:
    from spo_des.models.calibration.state import calibrate

    control, cal = scenario.control, scenario.edge.calibration
    return calibrate(
        scenario.task,
        control_dt_s=1.0 / control.rate_hz,
        **scenario.physics.world_kwargs(),
        episodes=cal.episodes,
        seed=cal.seed,
        variance_floor=cal.variance_floor,
    ).weights


def _residual_tube(scenario: Scenario) -> tuple[Weights, AutoEpsilon]:
    """W of the cloud models' residuals (the oracle's, or a learned checkpoint's, on its
    own policy's actions), the ε ``calibration.epsilon_rule`` reads from them and their
    χ² ε (the hold watch's, §5.7); with ``calibration.hold_share`` > 0 also the rows of
    chunks that start from a hold (§3.10)."""
    from spo_des.models.calibration.hold_starts import HoldStarts
    from spo_des.models.calibration.residual import calibrate_residual, nominal_drift
    from spo_des.sim.safe_stop import make_safe_stop

    control, cal = scenario.control, scenario.edge.calibration
    checkpoint = scenario.model.checkpoint if scenario.model.kind == "learned" else None
    dt_s = 1.0 / control.rate_hz
    holds = None
    if cal.hold_share > 0:
        holds = HoldStarts(
            cal.hold_share,
            (cal.hold_ticks_min, cal.hold_ticks_max),
            lambda task: make_safe_stop(task, scenario.edge, dt_s, scenario.control.quiescence),
        )
    tube = calibrate_residual(
        scenario.task,
        control_dt_s=1.0 / control.rate_hz,
        **scenario.physics.world_kwargs(),
        drift=nominal_drift(scenario),
        episodes=cal.episodes,
        seed=cal.seed,
        horizon=cal.horizon,
        variance_floor=cal.variance_floor,
        checkpoint=checkpoint,
        holds=holds,
    )
    epsilon = tube.epsilon(cal.epsilon_rule, cal.alpha)
    rows = tube.hold_rows(cal.epsilon_rule, cal.alpha)
    weights = tube.weights if rows is None else TubeWeights(tube.weights, rows)
    return weights, (epsilon, tube.epsilon("chi2", cal.alpha))
