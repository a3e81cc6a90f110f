"""``run_scenario``: a scenario file in, a complete results folder out."""

from __future__ import annotations

import dataclasses
import datetime
import hashlib
import os
import platform
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from spo_des.core.service_profile import read_profile
from spo_des.core.storage import atomic_write_json, atomic_write_text
from spo_des.scenario.loader import dump_yaml
from spo_des.sim.verifier import TubeWeights
from spo_des.study.executors import Executor
from spo_des.study.run_folder import RunFolder
from spo_des.study.runner import EpisodeJob, Progress, RunSummary, plan_jobs, run_jobs


def default_run_dir(scenario: Any, root: Path = Path("results")) -> Path:
    """``results/<scenario>/<run-id>``; the run id is the host's start time.

    The host clock names the folder only; nothing inside the simulation reads it.
    """
    stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
    return root / scenario.name / stamp


def latest_run_dir(scenario: Any, root: Path = Path("results")) -> Path | None:
    runs = sorted(p for p in (root / scenario.name).glob("*") if p.is_dir())
    return runs[-1] if runs else None


class Calibrator:
    """ε-tube weights per distinct (task, control, calibration settings), computed once.

    With ``calibration.kind: residual`` the tube is measured on the cloud models' own
    prediction residuals (src/spo_des/models/calibration/residual.py), and ``epsilon_base: auto`` is
    resolved here from it (``resolve``).
    """

    def __init__(self) -> None:
        self._cache: dict[tuple[Any, ...], np.ndarray | TubeWeights] = {}
        self._epsilon: dict[tuple[Any, ...], float] = {}
        self._watch: dict[tuple[Any, ...], float] = {}  # the hold watch's radius (§5.7)

    def __call__(self, scenario: Any) -> np.ndarray | TubeWeights:
        key = _calibration_key(scenario)
        if key not in self._cache and scenario.edge.calibration.kind == "residual":
            self._cache[key], self._epsilon[key], self._watch[key] = _residual_tube(scenario)
        if key not in self._cache and scenario.model.kind == "learned":
            # A learned model's tube is calibrated on its own training data (design.md §3.4),
            # stored in the checkpoint by `spo-des train`.
            from spo_des.models.runtime.learned import load_calibration

            cal = scenario.edge.calibration
            self._cache[key] = load_calibration(scenario.model.checkpoint, cal.variance_floor)
        if key not in self._cache:
            self._cache[key] = _state_tube(scenario)
        return self._cache[key]

    def resolve(self, scenario: Any) -> Any:
        """``scenario`` with ``epsilon_base: auto`` replaced by the calibrated number.

        The hold watch's radius, when not set, is then the tube's χ² ε whatever rule the
        chunks' ε follows (design.md §5.7): the watch compares two observations of a
        world at rest, not a prediction with the world.
        """
        if not scenario.edge.epsilon_auto:
            return scenario
        self(scenario)
        key = _calibration_key(scenario)
        edge = dataclasses.replace(
            scenario.edge, epsilon_base=self._epsilon[key], epsilon_auto=False
        )
        if (
            edge.hold_watch
            and edge.hold_watch_epsilon is None
            and self._watch[key] != edge.epsilon_base
        ):
            edge = dataclasses.replace(edge, hold_watch_epsilon=self._watch[key])
        return dataclasses.replace(scenario, edge=edge)


def _calibration_key(scenario: Any) -> tuple[Any, ...]:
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
        control.physics_substeps,
        cal.episodes,
        cal.seed,
        cal.variance_floor,
        scenario.model.kind,
        _checkpoint(scenario),
        *residual,
    )


def _state_tube(scenario: Any) -> np.ndarray:
    from spo_des.models.calibration.state import calibrate

    control, cal = scenario.control, scenario.edge.calibration
    return calibrate(
        scenario.task,
        control_dt_s=1.0 / control.rate_hz,
        physics_substeps=control.physics_substeps,
        episodes=cal.episodes,
        seed=cal.seed,
        variance_floor=cal.variance_floor,
    ).weights


def _residual_tube(scenario: Any) -> tuple[np.ndarray | TubeWeights, float, float]:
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
        physics_substeps=control.physics_substeps,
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
    return weights, epsilon, tube.epsilon("chi2", cal.alpha)


def _checkpoint(scenario: Any) -> str:
    return str(getattr(scenario.model, "checkpoint", "") or "")


def _versions() -> dict[str, str]:
    import importlib.metadata as md

    versions = {"python": platform.python_version()}
    for name in ("spo-des", "simpy", "pybullet", "numpy", "scipy", "pyarrow", "pandas"):
        try:
            versions[name] = md.version(name)
        except md.PackageNotFoundError:
            versions[name] = "not installed"
    return versions


def manifest(scenario: Any, jobs: list[EpisodeJob], overrides: Sequence[str]) -> dict[str, Any]:
    points = {job.key.point: job.key.point_label for job in jobs}
    return {
        "scenario": scenario.name,
        "source": scenario.source,
        "run_id": "",
        "seed": scenario.seed,
        "replicates": scenario.replicates,
        "overrides": list(overrides),
        "points": [
            {"index": p.index, "label": p.label, "values": p.values} for p in scenario.points()
        ]
        if points
        else [],
        "strategies": [
            {"label": s.label, "kind": s.kind, "params": dict(s.params)}
            for s in scenario.strategies
        ],
        "expected_episodes": [
            {"point": j.key.point, "strategy": j.key.strategy, "replicate": j.key.replicate}
            for j in jobs
        ],
        "cloud_service": [_service_source(p.index, p.scenario) for p in scenario.points()],
        "versions": _versions(),
    }


def _service_source(point: int, scenario: Any) -> dict[str, Any]:
    """Where a point's cloud service times come from (design.md §2.8): the cost model, or a
    recorded profile, named with its content hash so that a changed file is noticed."""
    path = scenario.cloud.service.samples_file
    if path is None:
        return {"point": point, "source": "cost_model"}
    return {
        "point": point,
        "source": "profile",
        "samples_file": path,
        "sha256": hashlib.sha256(Path(path).read_bytes()).hexdigest(),
        "samples": read_profile(path).samples,
    }


def prepare_scenario_models(scenario: Any) -> None:
    """``prepare_models``; a python factory's fault names where the factory was written."""
    from spo_des.models.runtime.factory import ModelFactoryError, prepare_models
    from spo_des.scenario.errors import ScenarioError

    try:
        prepare_models(scenario)
    except ModelFactoryError as error:
        file, line = scenario.model.factory_at or (scenario.source, None)
        raise ScenarioError(file, "model.factory", line, str(error)) from None


def open_run(
    scenario: Any, out_dir: Path, overrides: Sequence[str], **extra: Any
) -> tuple[RunFolder, list[EpisodeJob], dict[str, Any]]:
    """A run folder ready for episodes (design.md §6.4): the resolved scenario, the
    overrides, the models prepared, the episodes planned, the manifest (with ``extra``)
    written. Returns the folder, the planned episodes and the manifest."""
    folder = RunFolder(out_dir)
    folder.scenario_name = scenario.name
    atomic_write_text(
        out_dir / "scenario.yaml",
        dump_yaml(scenario.resolved, sort_keys=False, allow_unicode=True),
    )
    atomic_write_text(out_dir / "overrides.txt", "".join(f"{o}\n" for o in overrides))
    for point in scenario.points():
        prepare_scenario_models(point.scenario)
    planned = plan_jobs(scenario, Calibrator())
    info = manifest(scenario, planned, overrides)
    info.update(run_id=out_dir.name, **extra)
    atomic_write_json(out_dir / "manifest.json", info)
    return folder, planned, info


def run_scenario(
    scenario: Any,
    out_dir: Path,
    *,
    overrides: Sequence[str] = (),
    jobs: int | None = None,
    progress: Progress | None = None,
    report: bool = True,
    executor: Executor | None = None,
) -> RunSummary:
    """Run (or resume, when ``out_dir`` holds committed episodes) and write the summary."""
    started = time.time()  # host clock for the manifest's timings only
    folder, planned, info = open_run(scenario, out_dir, overrides)
    workers = jobs if jobs is not None else (os.cpu_count() or 1)
    summary = run_jobs(folder, planned, workers=workers, executor=executor, progress=progress)
    info["timings"] = {
        "wall_s": round(time.time() - started, 3),
        "workers": workers,
        "ran": summary.ran,
        "skipped": summary.skipped,
        "failed": len(summary.failures),
        "physics_substeps_stepped": summary.substeps_stepped,
        "physics_substeps_skipped": summary.substeps_skipped,
    }
    atomic_write_json(out_dir / "manifest.json", info)
    if report:
        from spo_des.analysis import write_report

        write_report(out_dir)
    return summary
