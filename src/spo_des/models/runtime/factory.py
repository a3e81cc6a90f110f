"""Builds the cloud's policy and world model from a scenario's ``model:`` section.

``kind: python`` calls a factory of your own, named by an import path
(``factory: "my_pkg.models:make_models"``) or by a name registered under the
``spo_des.models`` entry points: ``factory(task, scenario)`` returns ``(policy,
world_model)`` satisfying :class:`~spo_des.models.protocols.Policy` and
:class:`~spo_des.models.protocols.WorldModel` (docs/extending.md).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from spo_des.core.plugins import PluginError, describe_object, find
from spo_des.models.protocols import Policy, WorldModel, close_model

if TYPE_CHECKING:
    from spo_des.scenario.scenario import Scenario

MODEL_GROUP = "spo_des.models"


class ModelFactoryError(PluginError):
    """A ``kind: python`` factory that cannot be found or returned the wrong things."""


def resolve_factory(name: str) -> Callable[..., Any]:
    """The model factory ``name`` stands for: an import path or an entry point's name."""
    expected = (
        f"'package.module:make_models' or a name registered under the {MODEL_GROUP!r} entry points"
    )
    found = find(name, MODEL_GROUP, "make_models", expected, ModelFactoryError)
    if not callable(found):
        raise ModelFactoryError(f"{name!r} is {describe_object(found)}, not callable")
    return found


def call_factory(scenario: Scenario, task: Any) -> tuple[Policy, WorldModel]:
    """``factory(task, scenario)``, checked: a Policy and a WorldModel."""
    name = scenario.model.factory
    assert name is not None  # kind python: the scenario reader requires it
    made = resolve_factory(name)(task, scenario)
    if not (isinstance(made, tuple) and len(made) == 2):
        raise ModelFactoryError(
            f"{name!r} returned {describe_object(made)}; expected a (policy, world_model) tuple"
        )
    policy, world_model = made
    for value, protocol, method in ((policy, Policy, "act"), (world_model, WorldModel, "step")):
        if not isinstance(value, protocol):
            raise ModelFactoryError(
                f"{name!r} returned {describe_object(value)} as its {protocol.__name__}: "
                f"it has no {method}() method"
            )
    return policy, world_model


def make_models(scenario: Scenario, task: Any) -> tuple[Policy, WorldModel]:
    """``oracle``: the task's expert and a cloud-side PyBullet replica with nominal dynamics."""
    kind = scenario.model.kind
    if kind == "oracle":
        from spo_des.models.runtime.oracle import ExpertPolicy, OracleWorldModel

        control = scenario.control
        return ExpertPolicy(task), OracleWorldModel(
            task,
            control_dt_s=1.0 / control.rate_hz,
            **scenario.physics.world_kwargs(),
        )
    if kind == "learned":
        from spo_des.models.runtime.learned import load_learned

        assert scenario.model.checkpoint is not None  # the scenario reader requires it
        return load_learned(
            scenario.model.checkpoint, task, 1.0 / scenario.control.rate_hz, scenario.physics
        )
    if kind == "python":
        return call_factory(scenario, task)
    raise ValueError(f"unknown model kind {kind!r}")


def prepare_models(scenario: Scenario) -> None:
    """Work a run needs done once before its episodes start (in the parent process).

    The oracle needs nothing. A ``python`` factory is called once here, so that one
    returning the wrong things fails the run before any episode does
    (:class:`ModelFactoryError`). A learned model whose checkpoint does not exist yet is
    trained here when the scenario's ``model.train`` says how (collection and training
    take 10-30 minutes; see docs/learned_models.md), so that workers only ever load it.
    """
    if scenario.model.kind == "oracle":
        return
    if scenario.model.kind == "python":
        from spo_des.robot import make_task

        task = make_task(scenario.task)
        try:
            for model in call_factory(scenario, task):
                close_model(model)
        finally:
            task.close()
        return
    from spo_des.models.training.commands import ensure_checkpoint

    ensure_checkpoint(scenario)
