"""`write_report` and `write_summary`: a run folder's ``report/`` directory.

The report is deterministic: intervals are seeded from the run's seed, figures are
saved without volatile metadata, and tables are written with a fixed float format,
so reporting the same folder twice gives byte-identical files.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import pandas as pd

from spo_des.analysis import accuracy, crossings, detection, tables
from spo_des.analysis import document as doc
from spo_des.analysis.describe import describe_scenario
from spo_des.analysis.format import (
    completeness_blocks,
    metric_display,
    paired_display,
    success_display,
)
from spo_des.analysis.learned import model_card_blocks
from spo_des.analysis.load import Results, load

DEFAULT_BASELINES = ("blocking", "nftc")
METHODS = (
    "Means carry a 95% percentile-bootstrap interval (2000 resamples, seeded from the run's "
    "seed and the row's key, so the report is reproducible). Success rates carry a 95% Wilson "
    "score interval. Paired comparisons join each strategy to the baseline on the same sweep "
    "point and replicate (both saw the same scene, network and disturbances); they report the "
    "median paired difference (strategy − baseline) with a percentile-bootstrap interval over "
    "pairs, the relative change of the means with its interval, and a two-sided Wilcoxon "
    "signed-rank p-value, Holm-adjusted within each metric (over all points, baselines and "
    "strategies compared on it)."
)


def _seed(results: Results) -> int:
    for source in (results.manifest, results.scenario):
        if isinstance(source.get("seed"), int):
            return int(source["seed"])
    return 0


def resolve_baselines(results: Results, baselines: Sequence[str] | None) -> list[str]:
    """The argument, else scenario ``report.baselines``, else blocking and nftc; only
    those that ran are kept."""
    if baselines is None:
        report = results.scenario.get("report") or {}
        baselines = report.get("baselines") if isinstance(report, dict) else None
    chosen = list(baselines) if baselines else list(DEFAULT_BASELINES)
    return [b for b in chosen if b in results.strategies]


def _write_text(path: Path, text: str) -> Path:
    """Write via a temporary name and rename, so an interrupted report leaves no torn file."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text, encoding="utf-8", newline="\n")
    os.replace(tmp, path)
    return path


def _write_csv(frame: pd.DataFrame, path: Path) -> Path:
    text = frame.to_csv(index=False, float_format="%.10g", lineterminator="\n")
    return _write_text(path, text)


def _title(results: Results) -> str:
    name = results.manifest.get("scenario") or results.scenario.get("name") or "run"
    run_id = results.manifest.get("run_id") or results.run_dir.name
    return f"{name} / {run_id}"


class _Tables:
    """The estimate tables of one run, computed once for summary, report and CSVs."""

    def __init__(
        self, results: Results, baselines: Sequence[str] | None, paired: bool = True
    ) -> None:
        seed = _seed(results)
        eps, strategies, points = results.episodes, results.strategies, results.points
        self.baselines = resolve_baselines(results, baselines)
        self.metrics = tables.metric_table(eps, strategies, points, seed)
        self.success = tables.success_table(eps, strategies, points, seed)
        chosen = self.baselines if paired else []  # the summary shows no comparisons
        self.paired = tables.paired_table(eps, strategies, points, chosen, seed)
        self.detection = (
            detection.detection_table(eps, strategies, points)
            if detection.has_pushes(eps)
            else None
        )
        self.crossings = (
            accuracy.crossings(results, seed) if accuracy.noise_sizes(results) else None
        )


def _summary_blocks(results: Results, t: _Tables) -> list[doc.Block]:
    return [
        doc.Heading(f"Summary: {_title(results)}", 1),
        *completeness_blocks(results),
        doc.Table(metric_display(results, t.metrics, t.success, tables.SUMMARY_METRICS)),
        doc.Paragraph(
            "Mean [95% percentile-bootstrap CI]; success rate with a 95% Wilson interval. "
            "Full report: `report.md` / `report.html`."
        ),
    ]


def write_summary(run_dir: Path | str, baselines: Sequence[str] | None = None) -> Path:
    """Write ``report/summary.md`` (the short table the runner prints at the end)."""
    results = load(run_dir, with_ticks=False)
    out = results.run_dir / "report"
    text = doc.to_markdown(_summary_blocks(results, _Tables(results, baselines, paired=False)), out)
    return _write_text(out / "summary.md", text)


def _report_blocks(results: Results, t: _Tables, figures: list[Any]) -> list[doc.Block]:
    others = [m.column for m in tables.METRICS if m.column not in tables.SUMMARY_METRICS]
    epsilon = results.episodes["epsilon_base"].tolist()
    blocks: list[doc.Block] = [
        doc.Heading(f"Report: {_title(results)}", 1),
        *completeness_blocks(results),
        doc.Heading("What was simulated"),
        doc.Bullets(tuple(describe_scenario(results.scenario, results.manifest, epsilon))),
        doc.Heading("Outcome and efficiency per strategy"),
        doc.Table(success_display(results, t.success)),
        doc.Table(metric_display(results, t.metrics, None, tables.SUMMARY_METRICS)),
        doc.Heading("Fidelity and cost per strategy", 3),
        doc.Table(metric_display(results, t.metrics, None, others)),
    ]
    if t.detection is not None:
        blocks += [
            doc.Heading("Detection of pushes", 3),
            doc.Paragraph(detection.PARAGRAPH),
            doc.Table(detection.detection_display(results, t.detection)),
        ]
    if t.crossings is not None and not t.crossings.empty:
        blocks += [
            doc.Heading("Crossing points along the model error", 3),
            doc.Table(crossings.crossing_display(t.crossings)),
            doc.Paragraph(crossings.PARAGRAPH),
        ]
    blocks += [doc.Heading("Paired comparisons against the baselines")]
    if t.paired.empty:
        blocks.append(doc.Paragraph("No baseline ran in this scenario; no paired comparison."))
    else:
        blocks += [
            doc.Paragraph(f"Baselines: {', '.join(f'`{b}`' for b in t.baselines)}."),
            doc.Table(paired_display(results, t.paired)),
            doc.Bullets(tuple(_key_sentences(results, t.paired))),
        ]
    blocks += model_card_blocks(results.scenario, results.run_dir / "report")
    blocks.append(doc.Heading("Figures"))
    blocks += [doc.Image(f.path, f.caption) for f in figures]
    blocks += _replay_blocks(results.run_dir / "report" / "replays")
    blocks += [doc.Heading("Method"), doc.Paragraph(METHODS)]
    return blocks


def _replay_blocks(folder: Path) -> list[doc.Block]:
    """The replays ``spo-des report --replays`` drew into ``report/replays/``, if any."""
    files = sorted(folder.glob("*.gif")) + sorted(folder.glob("*.png")) if folder.is_dir() else []
    if not files:
        return []
    blocks: list[doc.Block] = [
        doc.Heading("Replays"),
        doc.Paragraph(
            "Replicate 0 of each strategy, simulated again from the run's scenario (the "
            "replay reproduced each episode's row) and drawn every 10th tick: simulated "
            "time, cache depth and K at the top, EXEC or HOLD on the right, amber 'outage' "
            "during a handover, a red frame with MISS where the verifier rejected an entry. "
            "A long episode is shown as a strip of key frames (its misses first)."
        ),
    ]
    for path in sorted(files, key=lambda f: f.stem):
        kind = "replay" if path.suffix == ".gif" else "key frames"
        blocks.append(doc.Image(path, f"{path.stem}: {kind}"))
    return blocks


#: The metrics the report says in sentences: both readings of the paper's discards and
#: hit rate (docs/paper_comparison.md).
HEADLINE = ("sim_time_s", "idle_s", "pred_discarded", "pred_flushed", "hit_rate", "hit_rate_ticks")


def _key_sentences(results: Results, paired: pd.DataFrame) -> list[str]:
    """Plain sentences for the headline metrics (all sentences are in paired.csv)."""
    keep = paired[paired["metric"].isin(HEADLINE)]
    many = len(results.points) > 1
    return [
        (f"{results.point_label(int(r['point']))}: " if many else "") + str(r["sentence"])
        for r in keep.to_dict("records")
    ]


def _clear(folder: Path, pattern: str) -> None:
    """Remove files a previous report wrote, so a folder never mixes two reports."""
    for stale in sorted(folder.glob(pattern)):
        stale.unlink()


def write_report(run_dir: Path | str, baselines: Sequence[str] | None = None) -> Path:
    """Write the full ``report/`` folder of a run and return its path."""
    from spo_des.analysis.figures import write_figures  # matplotlib only when drawing

    results = load(run_dir, with_ticks=False)  # the figures read the ticks they draw
    out = results.run_dir / "report"
    t = _Tables(results, baselines)
    for folder, pattern in ((out / "figures", "*.png"), (out / "tables", "*.csv")):
        folder.mkdir(parents=True, exist_ok=True)
        _clear(folder, pattern)
    figures = write_figures(results, t.metrics, t.success, t.baselines, out / "figures")
    _write_csv(t.metrics, out / "tables" / "metrics.csv")
    _write_csv(t.success, out / "tables" / "success.csv")
    _write_csv(t.paired, out / "tables" / "paired.csv")
    if t.detection is not None:
        _write_csv(t.detection, out / "tables" / "detection.csv")
    if t.crossings is not None:
        _write_csv(t.crossings, out / "tables" / "crossings.csv")
    if len(results.points) > 1:
        from spo_des.analysis.figures import sweep_differences

        _write_csv(sweep_differences(results), out / "tables" / "sweep_paired.csv")
    _write_csv(results.missing, out / "tables" / "missing_episodes.csv")
    _write_text(out / "summary.md", doc.to_markdown(_summary_blocks(results, t), out))
    blocks = _report_blocks(results, t, figures)
    _write_text(out / "report.md", doc.to_markdown(blocks, out))
    _write_text(out / "report.html", doc.to_html(blocks, f"Report: {_title(results)}"))
    return out
