"""What a change to the world model buys, on a finished checkpoint (docs/learned_models.md).

``python -m spo_des.tools.world_model_ablation CKPT --variant V [--out FILE.json]``

Every variant keeps the checkpoint's policy, data and validation scenes and measures on
the model card's own 200 held-out starts (``model_card.open_loop_error``), so the rows
differ in one thing:

- ``control``: the checkpoint's world model fine-tuned 12 more unrolled epochs, the plain
  loss (what more training alone gives);
- ``contact``: the same, with the windows that move an object drawn ``--weight`` times
  as often (the unrolled loss weighted by contact phase);
- ``closed_loop``: the same, on the data plus one β = 0 DAgger round of the final
  policy (its own closed-loop windows);
- ``ensemble``: ``--members`` − 1 members added by ``ensemble.train_members``, as
  ``spo-des train --ensemble M`` adds them, and the mean measured; with ``--save DIR``
  the checkpoint with its ensemble is written there (the spread calibrated as the card
  calibrates it).
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from dataclasses import asdict, replace
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa

from spo_des.core.storage import atomic_write_json, read_table
from spo_des.models.runtime import learned
from spo_des.models.runtime.ensemble import EnsembleWorldModel, write_ensemble
from spo_des.models.runtime.mlp import load_mlp
from spo_des.models.training import ensemble as ens
from spo_des.models.training.dagger import run_round
from spo_des.models.training.demonstrations import CollectConfig, demonstrations_path, from_table
from spo_des.models.training.evaluation import open_loop_starts
from spo_des.models.training.fit import TrainConfig
from spo_des.models.training.model_card import open_loop_error
from spo_des.models.training.multistep import MultiStepConfig, fit_multistep, window_starts
from spo_des.models.training.recipe import held_out_rows, round_table_of, validation_mask
from spo_des.robot import World, make_task

VARIANTS = ("control", "contact", "closed_loop", "ensemble")
#: An object moving faster than this (m/s) marks a tick as in contact.
MOVING_M_S = 0.01
#: The closed-loop round's seed stream (the recipe's DAgger rounds are 1 … 4).
CLOSED_LOOP_ROUND = 100


class Checkpoint:
    """A finished checkpoint's parts, and its recipe's validation scenes rebuilt."""

    def __init__(self, folder: Path) -> None:
        self.folder = folder
        self.card = learned.read_card(folder)
        self.table = read_table(demonstrations_path(folder))
        self.data = from_table(self.table)
        training = self.card["training"]
        fields = asdict(TrainConfig())
        self.config = replace(TrainConfig(), **{k: v for k, v in training.items() if k in fields})
        self.validation = held_out_rows(self.data, self.config)
        held = sorted(int(e) for e in np.unique(self.data.episode[self.validation]))
        if held != self.card["data"]["validation_episodes"]:
            raise ValueError(f"{folder}: the rebuilt validation scenes are not the card's")
        stored = json.loads((folder / learned.CALIBRATION_FILE).read_text())
        self.weights = np.asarray(stored["weights"], dtype=np.float64)
        self.task = make_task(self.card["task"])
        physics = learned.trained_physics(self.card)
        self.world = World(self.task, control_dt_s=self.card["data"]["control_dt_s"],
                           **physics.world_kwargs())  # fmt: skip
        self.policy, _ = learned.load_learned(folder, self.task)

    def starts(self) -> tuple[np.ndarray, np.ndarray]:
        """The card's open-loop starts (states) and the candidate rows left over."""
        scenes = int(self.card["closed_loop"]["episodes"])
        chosen, rest = open_loop_starts(self.data, self.validation, self.config.seed, scenes)
        return self.data.state[chosen], rest

    def close(self) -> None:
        self.world.close()
        self.task.close()


def contact_windows(data: Any, task: Any, horizon: int) -> np.ndarray:
    """Rows whose next ``horizon`` ticks move an object faster than ``MOVING_M_S``."""
    moving = np.zeros(data.rows, dtype=bool)
    for name, part in task.components().items():
        if name.endswith(".vel"):
            moving |= np.linalg.norm(data.next_state[:, part][:, :3], axis=1) > MOVING_M_S
    flag = np.zeros(data.rows, dtype=bool)
    for k in range(horizon):
        flag[: data.rows - k] |= moving[k:]
    return flag


def run(ckpt: Checkpoint, variant: str, weight: float, members: int, save: Path | None,
        jobs: int) -> dict[str, Any]:  # fmt: skip
    """One row of the ablation (the module docstring)."""
    starts, rest = ckpt.starts()
    data, validation = ckpt.data, ckpt.validation
    unrolled = replace(MultiStepConfig(), seed=7, max_epochs=min(12, ckpt.config.max_epochs))
    out: dict[str, Any] = {"variant": variant, "checkpoint": str(ckpt.folder)}
    if variant == "ensemble":
        found = ens.train_members(data, validation, ckpt.weights, ckpt.config, MultiStepConfig(),
                                  ens.EnsembleConfig(members=members), jobs=jobs)  # fmt: skip
        nets = [load_mlp(ckpt.folder / learned.WORLD_MODEL_FILE), *(m.model for m in found)]
        model: Any = EnsembleWorldModel(nets)
        count, out["spread"] = ens.calibrate_and_measure(
            ckpt.policy, model, ckpt.world, data, starts, rest, ckpt.weights, ckpt.config.seed
        )
        out["members"] = members
        if save is not None:
            shutil.rmtree(save, ignore_errors=True)
            shutil.copytree(ckpt.folder, save)
            write_ensemble(save, nets, {"spread_scale": model.scale.tolist(),
                                        "calibration_starts": count})  # fmt: skip
    else:
        window_weight, train = None, ~validation
        if variant == "contact":
            flag = contact_windows(data, ckpt.task, unrolled.horizon)
            window_weight = np.where(flag, weight, 1.0)
            out["contact_window_share"] = float(flag[window_starts(data, train, 10)].mean())
        if variant == "closed_loop":
            data, validation, rows = _with_closed_loop(ckpt)
            train = ~validation
            out["closed_loop_rows"] = rows
        init = load_mlp(ckpt.folder / learned.WORLD_MODEL_FILE)
        fitted = fit_multistep(init, data, train, validation, ckpt.weights, unrolled,
                               window_weight=window_weight)  # fmt: skip
        model = learned.LearnedWorldModel(fitted.model)
    error = open_loop_error(ckpt.policy, model, ckpt.world, starts, ckpt.weights,
                            ckpt.task.epsilon_default)  # fmt: skip
    out["inside_tube_share"] = error["inside_tube_share"]
    out["whitened_median"] = error["whitened_median"]
    out["checkpoint_inside_tube_share"] = ckpt.card["open_loop"]["inside_tube_share"]
    return out


def _with_closed_loop(ckpt: Checkpoint) -> tuple[Any, np.ndarray, int]:
    """The data plus one β = 0 round of the final policy on fresh scenes (as many as a
    DAgger round of the recipe), held out as the recipe holds out a round."""
    fields = CollectConfig.__dataclass_fields__
    collect = CollectConfig(
        **{k: v for k, v in ckpt.card["data"]["collect"].items() if k in fields}
    )
    scenes = int(ckpt.card["dagger"]["episodes_per_round"])
    episodes = run_round(ckpt.world, ckpt.policy, collect, CLOSED_LOOP_ROUND, 0.0, scenes)
    first = int(ckpt.data.episode.max()) + 1
    new = round_table_of(collect, episodes, CLOSED_LOOP_ROUND, first)
    data = from_table(pa.concat_tables([ckpt.table, new]))
    return data, validation_mask(data, ckpt.validation), int(new.num_rows)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m spo_des.tools.world_model_ablation",
                                     description=__doc__.split("\n\n")[0])  # fmt: skip
    parser.add_argument("checkpoint", type=Path)
    parser.add_argument("--variant", choices=VARIANTS, required=True)
    parser.add_argument("--weight", type=float, default=4.0, help="contact windows' weight")
    parser.add_argument("--members", type=int, default=5, help="ensemble size")
    parser.add_argument("--jobs", type=int, default=2, help="worker processes for members")
    parser.add_argument("--save", type=Path, help="write the checkpoint with its ensemble here")
    parser.add_argument("--out", type=Path, help="write the measurement here (JSON)")
    args = parser.parse_args(argv)
    if args.weight <= 0 or args.members < 2:
        print("error: --weight must be > 0 and --members at least 2", file=sys.stderr)
        return 2
    ckpt = Checkpoint(args.checkpoint)
    try:
        result = run(ckpt, args.variant, args.weight, args.members, args.save, args.jobs)
    finally:
        ckpt.close()
    if args.out is not None:
        atomic_write_json(args.out, result)
    share = result["inside_tube_share"]
    base = result["checkpoint_inside_tube_share"]
    ours = ", ".join(f"{share[k]:.3f}" for k in (0, 3, 9))
    theirs = ", ".join(f"{base[k]:.3f}" for k in (0, 3, 9))
    print(f"{args.variant}: inside ε at k = 1, 4, 10: {ours} (the checkpoint's: {theirs})")
    if "spread" in result:
        rho = result["spread"]["spearman_per_step"]
        print("spread-to-error Spearman at k = 1 … 10:", ", ".join(f"{r:.2f}" for r in rho))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
