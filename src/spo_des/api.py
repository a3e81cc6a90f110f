"""Scripting studies from Python: ``spo_des.run`` and ``spo_des.load_scenario``.

``run`` does what ``spo-des run`` does, with the same arguments, and writes the same
results folder, byte for byte::

    import spo_des

    results = spo_des.run("scenarios/handover.yaml", overrides=["network.rtt_ms=100"],
                          replicates=2, jobs=2, out="results/handover-100ms")
    results.episodes.groupby("strategy")["success"].mean()

A scenario may also be a dict, built in Python (a sweep, say): it is read as a file
with the same content would be, relative files resolved against ``base_dir``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import pandas as pd

    from spo_des.scenario import Scenario
    from spo_des.study.runner import RunSummary

#: The ``source`` a scenario given as a dict carries (errors name it, as they name a file).
PYTHON_SOURCE = "<python>"


def load_scenario(
    scenario: str | Path | Mapping[str, Any] | Scenario,
    overrides: Sequence[str] = (),
    *,
    replicates: int | None = None,
    base_dir: str | Path | None = None,
) -> Scenario:
    """A validated scenario from a file, a dict, or a Scenario (returned as it is).

    ``overrides`` are ``--set`` strings (``"network.rtt_ms=100"``); ``replicates`` is
    the shorthand for ``replicates=N``. A dict without ``name`` is named ``python``.
    Invalid input raises :class:`~spo_des.scenario.ScenarioError` naming the field
    (and, for a file, the line).
    """
    from spo_des.scenario import Scenario, parse_scenario
    from spo_des.scenario import load_scenario as load_file

    overrides = _with_replicates(overrides, replicates)
    if isinstance(scenario, Scenario):
        if overrides:
            raise ValueError("overrides apply to a file or a dict, not to a loaded Scenario")
        return scenario
    if isinstance(scenario, Mapping):
        document = {"name": "python", **scenario}
        directory = Path(base_dir) if base_dir is not None else Path.cwd()
        return parse_scenario(
            document, source=PYTHON_SOURCE, base_dir=directory, overrides=overrides
        )
    return load_file(Path(scenario), overrides)


def _with_replicates(overrides: Sequence[str], replicates: int | None) -> list[str]:
    """The overrides as the command line records them (``--replicates`` goes last)."""
    if isinstance(overrides, str):
        raise TypeError("overrides is a list of 'path=value' strings, not one string")
    result = list(overrides)
    if replicates is not None:
        result.append(f"replicates={replicates}")
    return result


@dataclass
class Results:
    """A finished run's folder, with its tables at hand."""

    folder: Path
    summary: RunSummary

    @property
    def episodes(self) -> pd.DataFrame:
        """One row per episode (``episodes.parquet``; columns: docs/report.md)."""
        import pandas as pd

        return pd.read_parquet(self.folder / "episodes.parquet")

    @property
    def ticks(self) -> pd.DataFrame:
        """One row per control tick of every episode (``ticks.parquet``)."""
        import pandas as pd

        return pd.read_parquet(self.folder / "ticks.parquet")

    @property
    def failures(self) -> list[tuple[str, str]]:
        """(episode, last line of its error) for every episode that failed."""
        return list(self.summary.failures)

    def report(self, baselines: Sequence[str] | None = None) -> Path:
        """Write the run's ``report/`` folder (as ``spo-des report``) and return its path."""
        from spo_des.analysis import write_report

        return write_report(self.folder, baselines=baselines)


def run(
    scenario: str | Path | Mapping[str, Any] | Scenario,
    overrides: Sequence[str] = (),
    *,
    replicates: int | None = None,
    jobs: int | None = None,
    out: str | Path | None = None,
    resume: bool = False,
    report: bool = False,
    executor: str = "local",
    scheduler: str | None = None,
    base_dir: str | Path | None = None,
) -> Results:
    """Run a scenario as ``spo-des run`` does and return its results.

    ``jobs`` defaults to the core count; ``out`` to ``results/<name>/<start time>``
    (an existing run there is an error unless ``resume``; a resume runs under the folder's
    own overrides, and other overrides or an edited scenario raise
    ``spo_des.study.resume.ResumeMismatch``). ``report=True`` also writes
    the report (``Results.report()`` does it later). The bytes of ``episodes.parquet``
    and ``ticks.parquet`` are those the command line writes for the same scenario and
    overrides, whatever ``jobs`` and ``executor``.
    """
    from spo_des.study.launch import make_executor
    from spo_des.study.run import default_run_dir, latest_run_dir, run_scenario

    written = _with_replicates(overrides, replicates)
    loaded = load_scenario(scenario, written, base_dir=base_dir)
    folder = Path(out) if out is not None else None
    if folder is None and resume:
        folder = latest_run_dir(loaded)
        if folder is None:
            raise FileNotFoundError(f"no earlier run of {loaded.name} to resume")
    folder = folder or default_run_dir(loaded)
    if (folder / "manifest.json").exists() and not resume:
        raise FileExistsError(f"{folder} already holds a run; pass resume=True or another out")
    if resume:  # the folder's own overrides and scenario, or ResumeMismatch (a ValueError)
        from spo_des.study.resume import check_resume, resume_overrides

        resumed = resume_overrides(folder, written)
        if resumed != written:
            written = resumed
            loaded = load_scenario(scenario, written, base_dir=base_dir)
        check_resume(loaded, folder)
    chosen = make_executor(executor, jobs, scheduler)
    summary = run_scenario(
        loaded,
        folder,
        overrides=written,
        jobs=chosen.workers,
        report=report,
        executor=chosen,
    )
    return Results(summary.folder, summary)
