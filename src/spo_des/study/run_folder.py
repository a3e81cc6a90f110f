"""The self-describing folder a run writes (design.md §6.4)."""

from __future__ import annotations

import json
import os
import stat
import tempfile
from pathlib import Path
from typing import Any

import pyarrow as pa

from spo_des.core.storage import atomic_write_json, atomic_write_table
from spo_des.schema.files import kind_of

PARTS = "parts"
#: What ``storage.atomic_write_bytes`` names a file while it is being written.
TEMPORARY_GLOB = ".*.tmp-*"


def folder_problem(path: Path) -> str | None:
    """Why ``path`` cannot hold a run folder, or None if it can (design.md §6.4).

    Asked before any work starts, so that a bad ``--out`` is one line, not a traceback
    after the progress bar. The folder itself is not created; whether the run could
    create it is tried with an empty folder made and removed at once in the nearest
    folder that exists (permissions alone do not tell: ``/proc`` is writable to root,
    and takes no new folder).
    """
    probe = path
    while True:
        try:
            mode = os.stat(probe).st_mode
            break
        except (FileNotFoundError, NotADirectoryError):
            if probe.parent == probe:
                return f"{path}: no folder of it exists"
            probe = probe.parent
        except OSError as error:
            return f"{path}: cannot be read: {error.strerror or error}"
    if not stat.S_ISDIR(mode):
        what = "a file" if stat.S_ISREG(mode) else kind_of(mode)
        where = "" if probe == path else f": {probe}"
        return f"{path}{where} is {what}, not a folder"
    try:
        os.rmdir(tempfile.mkdtemp(prefix=".spo-des-probe-", dir=probe))
    except OSError as error:
        return f"{path}: cannot create a folder in {probe}: {error.strerror or error}"
    return None


class RunFolder:
    """``results/<scenario>/<run-id>/``: resolved scenario, manifest, parts, results, report."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.scenario_name = ""
        (path / PARTS).mkdir(parents=True, exist_ok=True)

    def remove_temporaries(self) -> int:
        """Delete half-written files of a run that was killed; returns how many.

        A temporary name is never read as a result, so these are only litter; call
        this when no other process writes into the folder (a run owns its folder).
        """
        stale = [*self.path.glob(TEMPORARY_GLOB), *(self.path / PARTS).glob(TEMPORARY_GLOB)]
        for path in stale:
            path.unlink(missing_ok=True)
        return len(stale)

    def part_path(self, name: str, kind: str) -> Path:
        return self.path / PARTS / f"{name}.{kind}.parquet"

    def has_part(self, name: str) -> bool:
        # The ticks part is committed last, so its presence means both are complete.
        return self.part_path(name, "ticks").exists() and self.part_path(name, "episode").exists()

    def commit_part(self, name: str, episode: pa.Table, ticks: pa.Table) -> None:
        atomic_write_table(self.part_path(name, "episode"), episode)
        atomic_write_table(self.part_path(name, "ticks"), ticks)
        failure = self.path / PARTS / f"{name}.failure.json"
        failure.unlink(missing_ok=True)

    def record_failure(self, key: Any, error: str) -> None:
        row = {
            "scenario": self.scenario_name,
            "point": key.point,
            "point_label": key.point_label,
            "strategy": key.strategy,
            "strategy_kind": key.kind,
            "replicate": key.replicate,
            "error": error.strip().splitlines()[-1] if error.strip() else "",
            "traceback": error,
        }
        atomic_write_json(self.path / PARTS / f"{key.name}.failure.json", row)

    def failures(self) -> dict[str, dict[str, Any]]:
        found = {}
        for path in sorted((self.path / PARTS).glob("*.failure.json")):
            found[path.name.removesuffix(".failure.json")] = json.loads(path.read_text())
        return found
