"""How Bullet steps a world: the scenario's `physics:` section, declared here, once.

It lives beside ``World``, which takes these settings, so that the robot layer's own
tools (``robot.expert_rate``) and the scenario reader use one declaration (defaults,
bounds and meanings, ``schema.settings``); ``scenario.sections`` re-exports it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from spo_des.core.constants import CONTACT_ERP, PHYSICS_SUBSTEPS, SOLVER_ITERATIONS
from spo_des.schema.settings import setting


@dataclass(frozen=True)
class PhysicsConfig:
    """How Bullet steps every world of the scenario: the edge's, the replica's, the replays'.

    The defaults are the settings every result was computed with, kept by measurement:
    no faster setting was shown to be as faithful to a converged reference
    (docs/performance.md, "Physics settings").
    """

    substeps: int = setting(
        PHYSICS_SUBSTEPS,
        "`stepSimulation` calls per control tick (the physics step is Δt/`substeps`)",
        min=1,
        max=1_000,
    )
    solver_iterations: int = setting(
        SOLVER_ITERATIONS, "Bullet's constraint-solver iterations per step", min=1, max=10_000
    )
    contact_erp: float = setting(
        CONTACT_ERP,
        "Bullet's contact error reduction: the share of a penetration corrected per step, "
        "in (0, 1]",
        min=0,
        min_exclusive=True,
        max=1.0,
    )

    def world_kwargs(self) -> dict[str, Any]:
        """What ``robot.World`` takes of these settings, as keywords."""
        return {
            "physics_substeps": self.substeps,
            "solver_iterations": self.solver_iterations,
            "contact_erp": self.contact_erp,
        }

    def label(self) -> str:
        """``substeps/iterations/erp``, as the physics study's tables name a setting."""
        return f"{self.substeps}/{self.solver_iterations}/{self.contact_erp:g}"
