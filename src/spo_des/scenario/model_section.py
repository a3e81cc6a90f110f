"""The ``model:`` section: the oracle, a learned checkpoint, your own factory, and the
degraded oracle's prediction noise (design.md §4.8).

Split from ``sections.py`` so each module holds one section's fields and readers.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from spo_des.schema.fields import FieldError, Fields, check_number
from spo_des.schema.files import special_problem
from spo_des.schema.settings import internal, read_field, setting

MODEL_KINDS = ("oracle", "learned", "python")
#: How the oracle's replica starts a request (design.md §4.10): from the observation's
#: state vector, or from the edge world's complete simulator state.
SYNC_MODES = ("observation", "exact")
#: How the degraded oracle's error grows along a chunk
#: (``src/spo_des/models/runtime/prediction_noise.py``).
NOISE_GROWTHS = ("random_walk", "constant")


@dataclass(frozen=True)
class PredictionNoiseConfig:
    """Seeded error on the oracle's predicted states, in units of the tube's ``W``.

    ``size`` is the RMS of ``e`` that the error alone adds to one predicted state:
    after every world-model step for ``constant``, after the first for ``random_walk``,
    whose error then grows as ``size·√k`` after k steps.
    """

    size: float = setting(
        doc="RMS of `e` the error alone adds per draw, in the tube's W units (ε's units); "
        "≥ 0; 0 is the oracle itself",
        min=0,
    )
    growth: str = setting(
        "random_walk",
        "`random_walk`: one draw per world-model step, RMS `size·√k` after k steps; "
        "`constant`: each predicted state its own draw of RMS `size`",
        choices=NOISE_GROWTHS,
    )


#: DAgger rounds a ``train.betas`` list may ask for (each round collects and retrains).
MAX_DAGGER_ROUNDS = 100


def _betas(section: Fields, name: str, default: tuple[float, ...]) -> tuple[float, ...]:
    """DAgger's schedule: one expert share in [0, 1] per round."""
    raw = section.sequence(name, default)
    path = section.child(name)
    if len(raw) > MAX_DAGGER_ROUNDS:
        raise FieldError(path, f"expected at most {MAX_DAGGER_ROUNDS} rounds, got {len(raw)}")
    return tuple(check_number(b, f"{path}[{i}]", min=0.0, max=1.0) for i, b in enumerate(raw))


def _count(default: int, doc: str, *, min: int = 1) -> int:
    """A count of episodes or epochs: at most 100 000."""
    result: int = setting(default, doc, min=min, max=100_000)
    return result


@dataclass(frozen=True)
class TrainSpec:
    """How ``prepare_models`` trains a learned checkpoint that does not exist yet."""

    episodes: int = _count(60, "noisy expert demonstrations collected (2 – 100 000)", min=2)
    seed: int = setting(
        0, "collection, DAgger scenes, validation split, initial weights, batch order", min=0
    )
    max_epochs: int = _count(
        40, "the most epochs of every fit (early stopping usually ends sooner)"
    )
    betas: tuple[float, ...] = setting(
        (0.5, 0.2, 0.0, 0.0),
        "DAgger: the expert's per-tick share in each learner-driven round; `[]` is "
        "behaviour cloning only (at most 100 rounds)",
        read=_betas,
    )
    round_episodes: int = _count(20, "learner-driven episodes per DAgger round")
    chunk_rounds: int = setting(
        2,
        "rounds of the policy on the world model's predicted chunk states (0: none)",
        min=0,
        max=MAX_DAGGER_ROUNDS,
    )
    unrolled: bool = setting(True, "fine-tune the world model on the 10-step unrolled tube loss")
    policy_head: str = setting(
        "cartesian",
        "what the policy outputs: `joint` actions, or the gripper's `cartesian` twist",
        choices=("joint", "cartesian"),
    )
    policy_view: str = setting(
        "egocentric",
        "what the policy reads: the whole `state`, or the `egocentric` features",
        choices=("state", "egocentric"),
    )
    evaluation_episodes: int = _count(20, "closed-loop scenes of the model card's evaluation")
    ensemble: int = setting(
        1,
        "world models trained: 1 the recipe's own; M > 1 adds M − 1 members (own seed, own "
        "draw of the scenes) whose mean predicts and whose disagreement is the spread "
        "`spo_uncertain` reads (design.md §3.12); 1 – 16",
        min=1,
        max=16,
    )


@dataclass(frozen=True)
class ModelConfig:
    """Policy and world model on the cloud: the oracle, a learned checkpoint, or your own."""

    kind: str = setting(
        "oracle",
        "`oracle`: the expert policy and a PyBullet replica as world model; `learned`: a "
        "checkpoint (docs/learned_models.md); `python`: a factory of your own "
        "(docs/extending.md)",
        choices=MODEL_KINDS,
    )
    checkpoint: str | None = setting(
        None,
        "`learned` only (required there): the checkpoint, resolved against the scenario's "
        "folder; it must exist unless `train` says how to make it",
    )
    train: TrainSpec | None = setting(
        None,
        "`kind: learned` only: train the checkpoint if it is missing (below); `null`: the "
        "checkpoint must exist",
    )
    factory: str | None = setting(
        None,
        "`python` only (required there): `package.module:make_models` or an entry point's name",
    )
    prediction_noise: PredictionNoiseConfig | None = setting(
        None,
        "`kind: oracle` only (any other kind is a field error): the degraded oracle "
        "(design.md §4.8); `null` → no noise",
    )
    sync: str = setting(
        "observation",
        "`kind: oracle` only: how the replica starts a request. `observation`: from the "
        "observation's state vector, with no contact history (a real-to-sim model fed by "
        "sensors); `exact`: from the edge world's complete simulator state at that tick, "
        "contacts and solver warm start included (the paper's perfect predictor; DES only, "
        "live mode refuses it; design.md §4.10)",
        choices=SYNC_MODES,
    )
    #: Where ``factory`` was written (file, line), for errors found when it is called.
    factory_at: tuple[str, int | None] | None = internal(None)


def parse_model(fields: Fields, base_dir: Path) -> ModelConfig:
    """The checkpoint must exist only when it is used (``kind: learned``) and cannot be
    trained on demand (no ``train:`` section)."""
    kind = read_field(ModelConfig, fields, "kind")
    written = (
        fields.string("checkpoint") if kind == "learned" else fields.optional_string("checkpoint")
    )
    train = read_field(ModelConfig, fields, "train")
    if train is not None and kind != "learned":
        raise FieldError(fields.child("train"), "only a learned model can be trained")
    factory = fields.string("factory") if kind == "python" else fields.optional_string("factory")
    if factory is not None and kind != "python":
        raise FieldError(fields.child("factory"), "only a model of kind python has a factory")
    if factory is not None:
        from spo_des.models.runtime.factory import ModelFactoryError, resolve_factory

        try:
            resolve_factory(factory)
        except ModelFactoryError as error:
            raise FieldError(fields.child("factory"), str(error)) from None
    checkpoint: str | None = None
    if written is not None:
        path = Path(written).expanduser()
        path = path if path.is_absolute() else base_dir / path
        if kind == "learned" and train is None and not path.exists():
            raise FieldError(fields.child("checkpoint"), f"no such file: {path}")
        problem = special_problem(path)  # never read a pipe or a device
        if kind == "learned" and problem is not None:
            raise FieldError(fields.child("checkpoint"), problem)
        checkpoint = str(path)
    noise = _parse_prediction_noise(fields, kind)
    sync = read_field(ModelConfig, fields, "sync")
    if sync == "exact" and kind != "oracle":
        raise FieldError(
            fields.child("sync"),
            "only the oracle's replica can start from the edge's simulator state; "
            f"got kind {kind!r}",
        )
    fields.finish()
    return ModelConfig(kind, checkpoint, train, factory, noise, sync=sync)


def _parse_prediction_noise(fields: Fields, kind: str) -> PredictionNoiseConfig | None:
    """An absent or null ``prediction_noise:`` is the oracle as it is."""
    if fields.value("prediction_noise", None) is None:
        return None
    if kind != "oracle":
        raise FieldError(
            fields.child("prediction_noise"),
            f"only the oracle can be degraded (its actions stay the expert's); got kind {kind!r}",
        )
    noise: PredictionNoiseConfig = read_field(ModelConfig, fields, "prediction_noise")
    return noise
