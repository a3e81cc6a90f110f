"""Reports on run folders.

The folders are built here from synthetic frames written with the exact result
schema (`spo_des.core.results`): a fixture of the result FILES that the analysis reads,
not a stand-in for any simulator component.
"""

from __future__ import annotations

import base64
import io
import json
import re
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
import yaml
from PIL import Image

from spo_des.analysis import holm, load, write_report, write_summary
from spo_des.analysis.load import DERIVED_COLUMNS
from spo_des.analysis.tables import METRICS
from spo_des.core.results import EPISODE_SCHEMA, FAILURE_SCHEMA, TICK_SCHEMA

DT_S = 0.05
STRATEGIES = {
    "blocking": ("blocking", 0.60, 1),
    "nftc": ("nftc", 0.30, 10),
    "spo": ("spo", 0.12, 0),
}
RTT_MS = [50, 100]


def _ticks(point: int, label: str, replicate: int, rng: np.random.Generator) -> dict:
    """One episode's ticks; ``rng`` is the replicate's stream (shared by strategies)."""
    _, idle_fraction, k_fixed = STRATEGIES[label]
    n = 80 + 10 * point + int(rng.integers(0, 20))
    outage = np.zeros(n, dtype=bool)
    start = int(rng.integers(10, 40))
    outage[start : start + 8] = True
    hold = (rng.random(n) < idle_fraction * (1 + 0.5 * point)) | outage
    hold[:2] = True
    e_t = np.where(hold, np.nan, rng.gamma(2.0, 0.15, n))
    miss = np.nan_to_num(e_t) > 0.6
    k = np.full(n, k_fixed) if k_fixed else np.minimum(2 + np.arange(n) // 6, 20)
    depth = np.where(hold, 0, np.maximum(k - np.arange(n) % np.maximum(k, 1), 0))
    return {
        "point": np.full(n, point),
        "strategy": [label] * n,
        "replicate": np.full(n, replicate),
        "tick": np.arange(n),
        "t_s": np.arange(n) * DT_S,
        "executed": ~hold,
        "cache_depth": depth,
        "horizon_k": k,
        "e_t": e_t,
        "miss": miss,
        "miss_component": np.where(miss, "joint_pos_3", ""),
        "request_sent": hold,
        "replies_delivered": (~hold).astype(int),
        "outage": outage,
        "staleness_ms": np.where(hold, np.nan, RTT_MS[point] + 10 * rng.random(n)),
        "subgoals_done": np.minimum(np.arange(n) // 30, 3),
        "robot": np.zeros(n, dtype=int),
    }


def _episode(ticks: dict, point: int, label: str, replicate: int) -> dict:
    """The episode row that summarises ``ticks``, as the simulator would."""
    n = len(ticks["tick"])
    executed, miss = ticks["executed"], ticks["miss"]
    hits = int(np.sum(executed & ~miss))
    misses, empty = int(miss.sum()), int(ticks["request_sent"].sum())
    generated = int(ticks["horizon_k"].sum() // 2)
    e = ticks["e_t"][np.isfinite(ticks["e_t"])]
    stale = ticks["staleness_ms"][np.isfinite(ticks["staleness_ms"])]
    return {
        "scenario": "synthetic", "point": point, "point_label": f"network.rtt_ms={RTT_MS[point]}",
        "strategy": label, "strategy_kind": STRATEGIES[label][0], "replicate": replicate,
        "task": "stack_blocks", "success": bool(replicate % 3 != 2),
        "subgoals_done": 2 + (replicate % 2),
        "subgoals_total": 3, "end_reason": "success", "ticks": n, "sim_time_s": n * DT_S,
        "exec_steps": int(executed.sum()), "idle_s": float((~executed).sum() * DT_S),
        "hits": hits, "misses": misses, "empty_requests": empty,
        "hit_rate": hits / (hits + misses + empty), "requests": empty,
        "mean_K": float(ticks["horizon_k"].mean()), "pred_generated": generated,
        "pred_executed": min(generated, int(executed.sum())),
        "pred_discarded": generated - min(generated, int(executed.sum())),
        "pred_flushed": min(misses, generated - min(generated, int(executed.sum()))),
        "e_max": float(e.max()), "e_p95": float(np.percentile(e, 95)),
        "staleness_p50_ms": float(np.median(stale)),
        "staleness_p99_ms": float(np.percentile(stale, 99)),
        "bytes_up": 100 * empty, "bytes_down": 160 * generated, "cloud_busy_s": 0.01 * empty,
        "outage_s": float(ticks["outage"].sum() * DT_S), "epsilon_base": 0.6,
    }  # fmt: skip


def _scenario() -> dict:
    return {
        "name": "synthetic", "description": "schema fixture", "task": "stack_blocks",
        "control": {"rate_hz": 20, "max_steps": 400, "time_limit_s": 30},
        "physics": {"substeps": 12},
        "network": {"uplink": {"delay": {"distribution": "normal", "mean_ms": 25, "jitter_ms": 5},
                               "loss": {"model": "random", "p": 0.005}, "bandwidth_mbps": 100}},
        "cloud": {"servers": 1, "base_ms": 8, "per_step_ms": 0.5},
        "model": {"kind": "oracle"}, "edge": {"epsilon_base": 0.6},
        "strategies": {"blocking": {"strategy": "blocking"}, "nftc": {"strategy": "nftc", "k": 10},
                       "spo": {"strategy": "spo", "k_min": 2, "k_max": 20, "beta": 1}},
        "seed": 7, "replicates": 4, "sweep": {"network.rtt_ms": RTT_MS},
    }  # fmt: skip


def build_run(
    root: Path, points: int = 2, replicates: int = 4, drop: tuple = (), fail: tuple = ()
) -> Path:
    """Write a run folder; ``drop`` keys are left out, ``fail`` keys also get a failure row."""
    run = root / "synthetic" / "run-1"
    run.mkdir(parents=True)
    episodes: list[dict] = []
    expected: list[dict] = []
    ticks: dict[str, list] = {f.name: [] for f in TICK_SCHEMA}
    for point in range(points):
        for replicate in range(replicates):
            for label in STRATEGIES:
                expected.append({"point": point, "strategy": label, "replicate": replicate})
                if (point, label, replicate) in (*drop, *fail):
                    continue
                rng = np.random.default_rng([11, point, replicate])
                own = _ticks(point, label, replicate, rng)
                episodes.append(_episode(own, point, label, replicate))
                for name, values in own.items():
                    ticks[name].extend(list(values))
    pq.write_table(pa.Table.from_pylist(episodes, schema=EPISODE_SCHEMA), run / "episodes.parquet")
    pq.write_table(pa.Table.from_pydict(ticks, schema=TICK_SCHEMA), run / "ticks.parquet")
    if fail:
        rows = [{"scenario": "synthetic", "point": p, "point_label": "", "strategy": s,
                 "strategy_kind": s, "replicate": r, "error": "RuntimeError: IK diverged",
                 "traceback": "Traceback ..."} for p, s, r in fail]  # fmt: skip
        pq.write_table(pa.Table.from_pylist(rows, schema=FAILURE_SCHEMA), run / "failures.parquet")
    manifest = {
        "scenario": "synthetic", "run_id": "run-1", "seed": 7, "replicates": replicates,
        "points": [{"index": p, "label": f"network.rtt_ms={RTT_MS[p]}",
                    "values": {"network.rtt_ms": RTT_MS[p]}} for p in range(points)],
        "strategies": [{"label": s, "kind": k[0], "params": {}} for s, k in STRATEGIES.items()],
        "expected_episodes": expected, "versions": {"spo-des": "0.1.0"},
    }  # fmt: skip
    (run / "manifest.json").write_text(json.dumps(manifest), encoding="utf-8")
    (run / "scenario.yaml").write_text(
        yaml.safe_dump(_scenario(), sort_keys=False), encoding="utf-8"
    )
    return run


@pytest.fixture(scope="module")
def reported(tmp_path_factory: pytest.TempPathFactory) -> Path:
    run = build_run(tmp_path_factory.mktemp("runs"))
    write_report(run)
    return run


def _folder_bytes(folder: Path) -> dict[str, bytes]:
    return {p.relative_to(folder).as_posix(): p.read_bytes() for p in sorted(folder.rglob("*"))
            if p.is_file()}  # fmt: skip


def test_load_gives_frames_in_the_schema(reported: Path) -> None:
    results = load(reported)
    # the schema's columns, then the two the analysis derives (both readings of the paper)
    assert list(results.episodes.columns) == [*EPISODE_SCHEMA.names, *DERIVED_COLUMNS]
    blocking = results.episodes[results.episodes["strategy"] == "blocking"]
    assert (blocking["hit_rate_ticks"] == 0).all()  # its one action per request is no cache
    spo = results.episodes[results.episodes["strategy"] == "spo"]
    assert list(spo["hit_rate_ticks"]) == list(spo["exec_steps"] / spo["ticks"])
    assert list(results.ticks.columns) == TICK_SCHEMA.names
    assert list(results.failures.columns) == FAILURE_SCHEMA.names
    assert len(results.episodes) == 2 * 4 * 3
    assert results.failures.empty and results.missing.empty
    assert results.strategies == ["blocking", "nftc", "spo"]
    assert results.points == [0, 1]
    assert results.scenario["seed"] == 7 and results.manifest["run_id"] == "run-1"


def test_report_shows_both_readings_of_the_papers_metrics(reported: Path) -> None:
    summary = (reported / "report" / "summary.md").read_text(encoding="utf-8")
    header = summary.splitlines()[2]
    for column in ("hit_rate", "hit_rate_ticks", "pred_discarded", "pred_flushed"):
        assert f"| {column} " in header
    report = (reported / "report" / "report.md").read_text(encoding="utf-8")
    for noun in ("share of ticks served from the cache", "number of predictions flushed on a miss"):
        assert noun in report  # its key sentences name both readings
    paired = pd.read_csv(reported / "report" / "tables" / "paired.csv")
    assert {"hit_rate_ticks", "pred_flushed"} <= set(paired["metric"])


def test_report_writes_every_listed_file(reported: Path) -> None:
    out = reported / "report"
    names = set(_folder_bytes(out))
    expected_figures = {"horizon_k", "tracking_error", "idle", "discarded", "tradeoff",
                        "staleness_cdf", "timeline"}  # fmt: skip
    assert names == {
        "summary.md", "report.md", "report.html",
        *(f"figures/{f}.png" for f in expected_figures | {"sweep", "sweep_paired"}),
        *(f"tables/{t}.csv" for t in ["metrics", "success", "paired", "missing_episodes",
                                      "sweep_paired"]),
    }  # fmt: skip


def test_figures_are_non_blank_pngs(reported: Path) -> None:
    for path in sorted((reported / "report" / "figures").glob("*.png")):
        with Image.open(path) as image:
            pixels = np.asarray(image.convert("L"))
        assert pixels.shape[0] > 200 and pixels.shape[1] > 500, path.name
        assert np.count_nonzero(pixels < 128) > 500, path.name  # ink: text, lines, markers
        assert len(np.unique(pixels)) > 20, path.name


def test_html_embeds_every_image(reported: Path) -> None:
    html = (reported / "report" / "report.html").read_text(encoding="utf-8")
    sources = re.findall(r'src="([^"]*)"', html)
    assert len(sources) == 9
    assert all(s.startswith("data:image/png;base64,") for s in sources)
    assert not re.search(r"href=|url\(|<link|<script", html)
    first = sources[0].split(",", 1)[1]
    with Image.open(io.BytesIO(base64.b64decode(first))) as image:
        assert image.format == "PNG"


def test_report_describes_the_scenario(reported: Path) -> None:
    text = (reported / "report" / "report.md").read_text(encoding="utf-8")
    assert "- Task: stack_blocks" in text
    assert "- Control: 20 Hz, 12 physics substeps per tick" in text
    assert (
        "- Network uplink: delay 25 ms ± 5 ms jitter, normal distribution; random loss 0.5%; "
        "bandwidth 100 Mbit/s; transport —; ordering —" in text
    )
    assert "- Network downlink: —" in text
    assert "- Strategy `spo`: spo (k_min=2, k_max=20, beta=1)" in text
    assert "- Seed 7, 4 replicate(s)" in text
    assert "Warning" not in text


def test_paired_difference_has_the_right_sign(reported: Path) -> None:
    results = load(reported)
    paired = results.run_dir / "report" / "tables" / "paired.csv"
    table = pd.read_csv(paired)
    idle = {
        (r["point"], r["baseline"], r["strategy"]): r
        for r in table[table["metric"] == "idle_s"].to_dict("records")
    }
    eps = results.episodes.set_index(["point", "strategy", "replicate"])["idle_s"]
    for point in (0, 1):
        spo_minus_blocking = eps.loc[point, "spo"] - eps.loc[point, "blocking"]
        assert (spo_minus_blocking < 0).all()  # the fixture idles blocking more, every pair
        row = idle[(point, "blocking", "spo")]
        assert row["median_diff"] == pytest.approx(float(np.median(spo_minus_blocking)))
        assert row["diff_high"] < 0 and row["rel_change"] < 0
        assert re.fullmatch(
            r"spo's idle time was \d+% lower than blocking's \(better\); .*", row["sentence"]
        )
        assert idle[(point, "blocking", "nftc")]["median_diff"] < 0
    assert set(table["baseline"]) == {"blocking", "nftc"}
    pairs = sorted(set(zip(table["baseline"], table["strategy"], strict=True)))
    assert pairs == [("blocking", "nftc"), ("blocking", "spo"), ("nftc", "spo")]
    assert len(table) == 2 * 3 * len(METRICS)  # points × comparisons × metrics
    for _, family in table.groupby("metric"):  # Holm within each metric's 6 comparisons
        expected = holm(family["p_value"].to_numpy())
        np.testing.assert_allclose(family["p_holm"], expected, rtol=1e-9, equal_nan=True)


def test_sweep_paired_differences_pair_each_replicate_with_the_first_point(
    reported: Path,
) -> None:
    table = pd.read_csv(reported / "report" / "tables" / "sweep_paired.csv")
    first = table[table["point"] == 0]
    assert (first[["mean", "ci_low", "ci_high"]] == 0).all().all()  # x − x, every replicate
    eps = load(reported).episodes.set_index(["strategy", "point", "replicate"]).sort_index()
    for strategy in ("blocking", "spo"):
        for metric, column in (("idle_s", "idle_s"), ("success_rate", "success")):
            x = eps.loc[(strategy, 1), column].astype(float)
            y = eps.loc[(strategy, 0), column].astype(float)
            at = (table["point"] == 1) & (table["strategy"] == strategy)
            row = table[at & (table["metric"] == metric)]
            assert float(row["mean"].iloc[0]) == pytest.approx(float((x - y).mean()))
            assert row["ci_low"].iloc[0] <= row["mean"].iloc[0] <= row["ci_high"].iloc[0]
            assert int(row["n"].iloc[0]) == 4
    report = (reported / "report" / "report.md").read_text(encoding="utf-8")
    assert "Change from the first sweep point" not in report  # the caption is the figure's
    assert "mean over replicates r of x(point, r) − x(first point, r)" in report


def test_two_reports_are_byte_identical(tmp_path: Path, reported: Path) -> None:
    first = _folder_bytes(reported / "report")
    write_report(reported)
    assert _folder_bytes(reported / "report") == first


def test_missing_and_failed_episodes_are_reported(tmp_path: Path) -> None:
    run = build_run(tmp_path, points=1, replicates=3, drop=((0, "nftc", 1),), fail=((0, "spo", 2),))
    results = load(run)
    assert results.missing.to_dict("records") == [
        {"point": 0, "strategy": "nftc", "replicate": 1, "reason": "not written"},
        {"point": 0, "strategy": "spo", "replicate": 2, "reason": "RuntimeError: IK diverged"},
    ]
    summary = write_summary(run).read_text(encoding="utf-8")
    report = (write_report(run) / "report.md").read_text(encoding="utf-8")
    assert (run / "report" / "summary.md").read_text(encoding="utf-8") == summary
    for text in (summary, report):
        assert (
            "> **Warning.** **2 episode(s) are missing** from episodes.parquet (1 failed with "
            "an error, 1 were not written; 9 were expected)." in text
        )
        assert "| network.rtt_ms=50 | `spo` | 2 | RuntimeError: IK diverged |" in text
    assert report.index("Warning") < report.index("What was simulated")
    html = (run / "report" / "report.html").read_text(encoding="utf-8")
    assert '<div class="alert">' in html


def test_a_run_with_nothing_but_failures_is_still_reported(tmp_path: Path) -> None:
    keys = tuple((0, s, 0) for s in STRATEGIES)
    run = build_run(tmp_path, points=1, replicates=1, fail=keys)
    (run / "scenario.yaml").unlink()
    out = write_report(run)
    report = (out / "report.md").read_text(encoding="utf-8")
    assert "**3 episode(s) are missing** from episodes.parquet (3 failed with an error" in report
    assert "- Task: —" in report and "- Network uplink: —" in report
    assert "| `spo` | 0 | — | — | — | — | — |" in report
    assert len(list((out / "figures").glob("*.png"))) == 7


def test_the_report_says_what_an_automatic_epsilon_is_and_the_epsilons_the_episodes_ran_at():
    from spo_des.analysis.describe import describe_scenario

    def edge_line(edge: dict, used: list[float]) -> str:
        (line,) = [x for x in describe_scenario({"edge": edge}, {}, used) if x.startswith("Edge")]
        return line

    conformal = {
        "epsilon_base": "auto",
        "calibration": {"alpha": 0.01, "epsilon_rule": "conformal"},
    }
    line = edge_line(conformal, [11.5, 11.5])
    assert "ε_base auto = 11.5 (the residual tube's conformal quantile at 1 − 1%" in line
    assert "misses about 1% of the time" in line
    chi2 = {"epsilon_base": "auto", "calibration": {"alpha": 0.05, "epsilon_rule": "chi2"}}
    assert "sqrt(χ²) quantile at 1 − 5%" in edge_line(chi2, [7.25])
    older = {"epsilon_base": "auto", "calibration": {"alpha": 0.01}}  # before the rule existed
    assert "sqrt(χ²) quantile at 1 − 1%" in edge_line(older, [7.25])
    assert "ε_base 20 in the file; the episodes ran at 7.25, 20," in edge_line(
        {"epsilon_base": 20}, [20.0, 7.25]
    )
    assert edge_line({"epsilon_base": 20}, [20.0]).startswith("Edge: ε_base 20, verify")


def test_sweep_points_with_long_labels_are_numbered_in_the_figures_and_keyed_in_captions(
    tmp_path: Path,
) -> None:
    """Two-key labels too long for a tick are numbered; the caption says which is which."""
    from spo_des.analysis.figures import point_names, sweep_key

    run = build_run(tmp_path, points=2)
    assert point_names(load(run)) == {
        0: f"network.rtt_ms={RTT_MS[0]}",
        1: f"network.rtt_ms={RTT_MS[1]}",
    }
    assert sweep_key(load(run)) == ""
    manifest = json.loads((run / "manifest.json").read_text(encoding="utf-8"))
    long = [f"task=put_groceries_in_cupboard, network.rtt_ms={ms}" for ms in RTT_MS[:2]]
    for entry, label in zip(manifest["points"], long, strict=True):
        entry["label"] = label
        entry["values"] = {
            "task": "put_groceries_in_cupboard",
            "network.rtt_ms": RTT_MS[entry["index"]],
        }
    (run / "manifest.json").write_text(json.dumps(manifest), encoding="utf-8")
    results = load(run)
    assert point_names(results) == {0: "0", 1: "1"}
    assert sweep_key(results) == f" Sweep points: 0: {long[0]}; 1: {long[1]}."
    write_report(run)
    assert f"Sweep points: 0: {long[0]}; 1: {long[1]}." in (run / "report" / "report.md").read_text(
        encoding="utf-8"
    )


def test_the_idle_and_discarded_figures_start_their_y_axis_at_zero(reported: Path) -> None:
    """A quantity's axis starts at 0 (the fixture idles 0.2-0.6 s: autoscale would not)."""
    import matplotlib.pyplot as plt

    from spo_des.analysis.figures import metric_figure, tradeoff_figure
    from spo_des.analysis.tables import metric_table

    results = load(reported)
    table = metric_table(results.episodes, results.strategies, results.points, 0)
    colours = {s: f"C{i}" for i, s in enumerate(results.strategies)}
    labels = {p: str(p) for p in results.points}
    for column in ("idle_s", "pred_discarded"):
        fig = metric_figure(table, column, results.strategies, labels, colours)
        low, high = fig.axes[0].get_ylim()
        assert low == 0.0 and high > 0.0, column
        plt.close(fig)
    fig = tradeoff_figure(table, results.points[0], results.strategies, colours)
    assert fig.axes[0].get_ylim()[0] == 0.0 and fig.axes[0].get_xlim()[0] == 0.0
    plt.close(fig)
