"""What a fuzzer beside a good edge costs it: idle time and service time, with and without.

``python -m spo_des.tools.live_fuzz_check [--pairs N] [--seconds S] [--keys] [--out DIR]``

One ``spo-des serve scenarios/live_check.yaml`` on loopback (with ``--keys``: CURVE,
the fuzzer holding a listed key and an unlisted one). Then ``--pairs`` times: a good
edge (``spo-des live``) runs spo on live_check with a time limit of ``--seconds`` alone,
then again beside ``python -m spo_des.tools.live_fuzz``, started just before the edge
and stopped when it ends. Each pair is the same episode (replicate 0, the
same seeded draws), so what differs is what the fuzzer takes from the machine. Prints
the mean idle time and the p99 of the requests' service time (as the edge saw it:
send to reply; and the server's compute) of each side, and the fuzzer's tally.
Measured on a shared machine: compare the two sides of one run, not runs.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow.parquet as pq

SCENARIO = Path("scenarios/live_check.yaml")
SPO_ONLY = "strategies={spo: {k_min: 2, k_max: 10, beta: 1}}"
#: A cap on a fuzzer's run; it is stopped when its edge's run ends.
FUZZ_CAP_S = 3600.0


def _spo_des(*words: str) -> list[str]:
    return [sys.executable, "-m", "spo_des.cli", *words]


def _edge(address: str, out: Path, seconds: float, keys: Path | None) -> dict[str, Any]:
    """One live episode of spo; its idle time, end and requests' service times (µs)."""
    command = _spo_des(
        "live", str(SCENARIO), "--server", address, "--out", str(out), "--no-report",
        "--set", SPO_ONLY, "--set", f"control.time_limit_s={seconds:g}", "--set", "replicates=1",
    )  # fmt: skip
    if keys is not None:
        command += ["--keys", str(keys / "good")]
    subprocess.run(command, check=True, capture_output=True, text=True)
    row = pq.read_table(out / "episodes.parquet").to_pylist()[0]
    hops = pq.read_table(out / "edge_profile.parquet").column("service_us").to_pylist()
    return {"idle_s": row["idle_s"], "end": row["end_reason"], "ticks": row["ticks"],
            "hop_us": hops}  # fmt: skip


def _fuzz(address: str, seconds: float, seed: int, keys: Path | None) -> subprocess.Popen[str]:
    command = [sys.executable, "-m", "spo_des.tools.live_fuzz", str(SCENARIO), address,
               "--seconds", f"{seconds:g}", "--seed", str(seed)]  # fmt: skip
    if keys is not None:
        command += ["--keys", str(keys / "buggy"), "--unlisted-keys", str(keys / "stranger")]
    child = subprocess.Popen(command, stdout=subprocess.PIPE, text=True)
    assert child.stdout is not None
    child.stdout.readline()  # "fuzzing ADDRESS": its sockets are up
    return child


def _keys(root: Path) -> Path:
    """Keys for the good edge, a listed fuzzer and an unlisted one aimed at this server."""
    import shutil

    from spo_des.live.auth import make_keys

    make_keys(root / "ours", ["good", "buggy"])
    make_keys(root / "theirs", ["stranger"])
    stranger = root / "ours" / "stranger"
    shutil.copytree(root / "theirs" / "stranger", stranger)
    shutil.copyfile(root / "ours" / "server" / "server.key", stranger / "server.key")
    return root / "ours"


def measure(pairs: int, seconds: float, use_keys: bool, work: Path) -> dict[str, Any]:
    keys = _keys(work / "keys") if use_keys else None
    profile = work / "server_profile.parquet"
    serve = _spo_des("serve", str(SCENARIO), "--bind", "tcp://127.0.0.1:*")
    serve += ["--profile", str(profile)]
    if keys is not None:
        serve += ["--keys", str(keys / "server")]
    server = subprocess.Popen(serve, stdout=subprocess.PIPE, text=True)
    assert server.stdout is not None
    address = next(line for line in server.stdout if line.startswith("serving ")).split(" on ")[1]
    address = address.strip()
    sides: dict[str, list[dict[str, Any]]] = {"alone": [], "fuzzed": []}
    tallies = []
    try:
        for pair in range(pairs):
            sides["alone"].append(_edge(address, work / f"alone{pair}", seconds, keys))
            fuzzer = _fuzz(address, FUZZ_CAP_S, pair, keys)
            try:
                sides["fuzzed"].append(_edge(address, work / f"fuzzed{pair}", seconds, keys))
            finally:
                fuzzer.terminate()
            out, _ = fuzzer.communicate()
            tallies.append(json.loads(out.splitlines()[-1]))
    finally:
        server.terminate()
        stopped = server.communicate()[0].strip().splitlines()[-1]
    return {"sides": {k: _summary(v) for k, v in sides.items()}, "fuzzer": _tally(tallies),
            "server": stopped}  # fmt: skip


def _summary(runs: list[dict[str, Any]]) -> dict[str, Any]:
    hops = np.asarray([h for run in runs for h in run["hop_us"]], dtype=float) / 1000.0
    return {
        "episodes": len(runs),
        "ends": sorted({run["end"] for run in runs}),
        "ticks": [run["ticks"] for run in runs],
        "idle_s": [run["idle_s"] for run in runs],
        "idle_s_mean": round(float(np.mean([run["idle_s"] for run in runs])), 4),
        "requests": int(hops.size),
        "service_ms_p50": round(float(np.percentile(hops, 50)), 3),
        "service_ms_p99": round(float(np.percentile(hops, 99)), 3),
    }


def _tally(results: list[dict[str, Any]]) -> dict[str, Any]:
    total: dict[str, dict[str, int]] = {}
    for result in results:
        for kind, counts in result["tally"].items():
            for outcome, n in counts.items():
                total.setdefault(kind, {}).setdefault(outcome, 0)
                total[kind][outcome] += n
    frames = sum(counts["sent"] for counts in total.values())
    seconds = sum(result["seconds"] for result in results)
    return {"frames": frames, "seconds": round(seconds, 1), "tally": total}


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="python -m spo_des.tools.live_fuzz_check")
    parser.add_argument("--pairs", type=int, default=5)
    parser.add_argument("--seconds", type=float, default=10.0, help="each episode's time limit")
    parser.add_argument("--keys", action="store_true", help="CURVE, with a listed fuzzer")
    parser.add_argument("--out", type=Path, help="keep the runs and result.json here")
    args = parser.parse_args(argv)
    work = args.out or Path(tempfile.mkdtemp(prefix="spo-des-fuzz-check-"))
    work.mkdir(parents=True, exist_ok=True)
    result = measure(args.pairs, args.seconds, args.keys, work)
    (work / "result.json").write_text(json.dumps(result, indent=1), encoding="utf-8")
    alone, fuzzed = result["sides"]["alone"], result["sides"]["fuzzed"]
    for name, side in (("alone", alone), ("beside the fuzzer", fuzzed)):
        print(f"{name}: {side['episodes']} episodes ({', '.join(side['ends'])}), idle "
              f"{side['idle_s_mean']:.3f} s mean, service p50 {side['service_ms_p50']:.2f} ms, "
              f"p99 {side['service_ms_p99']:.2f} ms over {side['requests']} requests")  # fmt: skip
    idle = fuzzed["idle_s_mean"] / alone["idle_s_mean"] - 1
    p99 = fuzzed["service_ms_p99"] / alone["service_ms_p99"]
    fuzz = result["fuzzer"]
    print(f"idle {idle:+.1%}, p99 service ×{p99:.2f}; the fuzzer sent {fuzz['frames']} frames "
          f"in {fuzz['seconds']} s; server {result['server']}")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
