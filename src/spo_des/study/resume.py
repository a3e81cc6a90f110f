"""Resuming a run folder: the scenario and overrides are the folder's own (design.md §6.4).

A resume finishes the run that the folder holds, so it must run the episodes left
under the very scenario the committed ones ran under. What ``--set`` overrides the run
was started with is in ``overrides.txt``; what they resolved to, ``scenario.yaml``.
A resume given no ``--set`` takes the folder's; one given others, or a scenario file
that now resolves to anything else, is refused with one line naming the difference.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from spo_des.scenario.loader import dump_yaml


class ResumeMismatch(ValueError):
    """A resume whose scenario or overrides are not those of the run in its folder."""


def recorded_overrides(out_dir: Path) -> list[str] | None:
    """The ``--set`` overrides the run in ``out_dir`` was started with (None: no run)."""
    path = out_dir / "overrides.txt"
    if not path.is_file():
        return None
    return [line for line in path.read_text(encoding="utf-8").splitlines() if line]


def resume_overrides(out_dir: Path, given: Sequence[str]) -> list[str]:
    """The overrides a resume of ``out_dir`` runs under (design.md §6.4): the folder's
    own. None given means those; others given are refused (``ResumeMismatch``)."""
    recorded = recorded_overrides(out_dir)
    if recorded is None or list(given) == recorded:
        return list(given)
    if not given:
        return recorded
    raise ResumeMismatch(
        f"cannot resume {out_dir}: its run was started with {_set_words(recorded)}, not"
        f" {_set_words(given)} (leave --set out to resume with the run's own)"
    )


def check_resume(scenario: Any, out_dir: Path) -> None:
    """Refuse to resume ``out_dir`` under a scenario other than its run's: the resolved
    scenario must be the folder's ``scenario.yaml`` (an edited file is a new experiment)."""
    written = out_dir / "scenario.yaml"
    if not written.is_file():
        return
    text = dump_yaml(scenario.resolved, sort_keys=False, allow_unicode=True)
    if written.read_text(encoding="utf-8") == text:
        return
    import yaml

    found = first_difference(yaml.safe_load(text), yaml.safe_load(written.read_text()))
    path, here, there = found or ("", "the same", "the same")
    raise ResumeMismatch(
        f"cannot resume {out_dir}: {scenario.source} gives {path or 'the scenario'} = {here},"
        f" where the run's scenario.yaml has {there} (start a new run with another --out)"
    )


def first_difference(ours: Any, theirs: Any, path: str = "") -> tuple[str, str, str] | None:
    """The first dotted path where two documents differ and both values there (``absent``
    for a field only one of them has); None when they are equal."""
    if isinstance(ours, dict) and isinstance(theirs, dict):
        for key in [*ours, *(k for k in theirs if k not in ours)]:
            child = f"{path}.{key}" if path else str(key)
            if key not in ours or key not in theirs:
                return child, _shown(ours, key), _shown(theirs, key)
            found = first_difference(ours[key], theirs[key], child)
            if found is not None:
                return found
        return None
    if isinstance(ours, list) and isinstance(theirs, list) and len(ours) == len(theirs):
        for index, (mine, other) in enumerate(zip(ours, theirs, strict=True)):
            found = first_difference(mine, other, f"{path}[{index}]")
            if found is not None:
                return found
        return None
    if ours == theirs and type(ours) is type(theirs):
        return None
    return path, _flow(ours), _flow(theirs)


def _shown(document: dict[Any, Any], key: Any) -> str:
    return _flow(document[key]) if key in document else "absent"


def _flow(value: Any) -> str:
    """A value as one line of YAML (``5.0``, ``[0.5, 0.2]``, ``{k: 2}``)."""
    text = dump_yaml(value, default_flow_style=True, width=1_000).strip()
    return text.removesuffix("...").strip()


def _set_words(overrides: Sequence[str]) -> str:
    return " ".join(f"--set {o}" for o in overrides) if overrides else "no --set"
