"""``run_scenario``: a scenario file in, a complete results folder out."""

from __future__ import annotations

import datetime
import hashlib
import os
import platform
import time
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from spo_des.core.service_profile import read_profile
from spo_des.core.storage import atomic_write_json, atomic_write_text
from spo_des.scenario.loader import dump_yaml
from spo_des.study.calibrate import Calibrator
from spo_des.study.executors import Executor
from spo_des.study.run_folder import RunFolder
from spo_des.study.runner import EpisodeJob, Progress, RunSummary, plan_jobs, run_jobs

if TYPE_CHECKING:
    from spo_des.scenario.scenario import Scenario


def default_run_dir(scenario: Scenario, root: Path = Path("results")) -> Path:
    """``results/<scenario>/<run-id>``; the run id is the host's start time.

    The host clock names the folder only; nothing inside the simulation reads it.
    """
    stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
    return root / scenario.name / stamp


def latest_run_dir(scenario: Scenario, root: Path = Path("results")) -> Path | None:
    runs = sorted(p for p in (root / scenario.name).glob("*") if p.is_dir())
    return runs[-1] if runs else None


def _versions() -> dict[str, str]:
    import importlib.metadata as md

    versions = {"python": platform.python_version()}
    for name in ("spo-des", "simpy", "pybullet", "numpy", "scipy", "pyarrow", "pandas"):
        try:
            versions[name] = md.version(name)
        except md.PackageNotFoundError:
            versions[name] = "not installed"
    return versions


def manifest(
    scenario: Scenario, jobs: list[EpisodeJob], overrides: Sequence[str]
) -> dict[str, Any]:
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
            {"label": s.label, "kind": s.kind, "params": s.values()} for s in scenario.strategies
        ],
        "expected_episodes": [
            {"point": j.key.point, "strategy": j.key.strategy, "replicate": j.key.replicate}
            for j in jobs
        ],
        "cloud_service": [_service_source(p.index, p.scenario) for p in scenario.points()],
        "versions": _versions(),
    }


def _service_source(point: int, scenario: Scenario) -> dict[str, Any]:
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


def prepare_scenario_models(scenario: Scenario) -> None:
    """``prepare_models``; a python factory's fault names where the factory was written."""
    from spo_des.models.runtime.factory import ModelFactoryError, prepare_models
    from spo_des.scenario.errors import ScenarioError

    try:
        prepare_models(scenario)
    except ModelFactoryError as error:
        file, line = scenario.model.factory_at or (scenario.source, None)
        raise ScenarioError(file, "model.factory", line, str(error)) from None


def open_run(
    scenario: Scenario, out_dir: Path, overrides: Sequence[str], **extra: Any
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
    scenario: Scenario,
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
