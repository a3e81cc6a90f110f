"""Builds the cloud's policy and world model from a scenario's ``model:`` section."""

from __future__ import annotations

from typing import Any

from spo_des.models.protocols import Policy, WorldModel


def make_models(scenario: Any, task: Any) -> tuple[Policy, WorldModel]:
    """``oracle``: the task's expert and a cloud-side PyBullet replica with nominal dynamics."""
    kind = scenario.model.kind
    if kind == "oracle":
        from spo_des.models.oracle import ExpertPolicy, OracleWorldModel

        control = scenario.control
        return ExpertPolicy(task), OracleWorldModel(
            task,
            control_dt_s=1.0 / control.rate_hz,
            physics_substeps=control.physics_substeps,
        )
    if kind == "learned":
        from spo_des.models.learned import load_learned

        return load_learned(scenario.model.checkpoint, task, 1.0 / scenario.control.rate_hz)
    raise ValueError(f"unknown model kind {kind!r}")


def prepare_models(scenario: Any) -> None:
    """Work a run needs done once before its episodes start (in the parent process).

    The oracle needs nothing. A learned model whose checkpoint does not exist yet is
    trained here when the scenario's ``model.train`` says how (collection and training
    take 10-30 minutes; see docs/learned_models.md), so that workers only ever load it.
    """
    if scenario.model.kind == "oracle":
        return
    from spo_des.models.commands import ensure_checkpoint

    ensure_checkpoint(scenario)
