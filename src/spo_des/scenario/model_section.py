"""The ``model:`` section: the oracle, a learned checkpoint, your own factory, and the
degraded oracle's prediction noise (design.md §4.8).

Split from ``sections.py`` so each module holds one section's fields and readers.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from spo_des.schema.fields import FieldError, Fields, check_number
from spo_des.schema.files import special_problem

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

    size: float = 0.0
    growth: str = "random_walk"


@dataclass(frozen=True)
class TrainSpec:
    """How ``prepare_models`` trains a learned checkpoint that does not exist yet."""

    episodes: int = 60  # noisy expert demonstrations to collect
    seed: int = 0  # collection, split, initialisation and minibatch order
    max_epochs: int = 40  # early stopping usually ends sooner
    #: DAgger: the expert's per-tick share in each learner-driven round (() = BC only).
    betas: tuple[float, ...] = (0.5, 0.2, 0.0, 0.0)
    round_episodes: int = 20  # learner-driven episodes per DAgger round
    #: Rounds of the policy on the world model's predicted chunk states (0: none).
    chunk_rounds: int = 2
    unrolled: bool = True  # fine-tune the world model on the 10-step unrolled loss
    policy_head: str = "cartesian"  # the policy network's output: joint | cartesian
    policy_view: str = "egocentric"  # what the policy network reads: state | egocentric
    evaluation_episodes: int = 20  # the model card's closed-loop scenes


@dataclass(frozen=True)
class ModelConfig:
    """Policy and world model on the cloud: the oracle, a learned checkpoint, or your own."""

    kind: str = "oracle"
    checkpoint: str | None = None  # absolute, resolved against the scenario's folder
    train: TrainSpec | None = None  # learned only: train the checkpoint if it is missing
    factory: str | None = None  # python only: 'package.module:make_models' or an entry point
    #: oracle only: the degraded oracle (None: predictions as the replica computes them)
    prediction_noise: PredictionNoiseConfig | None = None
    #: Where ``factory`` was written (file, line), for errors found when it is called.
    factory_at: tuple[str, int | None] | None = field(default=None, compare=False)
    #: oracle only: the replica starts each request from the observation's state vector
    #: (``observation``, a real-to-sim model fed by sensors) or from the edge world's
    #: complete simulator state (``exact``, the paper's perfect predictor; DES only).
    sync: str = "observation"


def parse_model(fields: Fields, base_dir: Path) -> ModelConfig:
    """The checkpoint must exist only when it is used (``kind: learned``) and cannot be
    trained on demand (no ``train:`` section)."""
    kind = fields.string("kind", "oracle", choices=MODEL_KINDS)
    written = (
        fields.string("checkpoint") if kind == "learned" else fields.optional_string("checkpoint")
    )
    train = _parse_train(fields)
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
    sync = fields.string("sync", "observation", choices=SYNC_MODES)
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
    section = fields.mapping("prediction_noise")
    config = PredictionNoiseConfig(
        size=section.number("size", min=0),
        growth=section.string("growth", "random_walk", choices=NOISE_GROWTHS),
    )
    section.finish()
    return config


#: DAgger rounds a ``train.betas`` list may ask for (each round collects and retrains).
MAX_DAGGER_ROUNDS = 100


def _betas(section: Fields) -> tuple[float, ...]:
    """DAgger's schedule: one expert share in [0, 1] per round."""
    raw = section.sequence("betas", TrainSpec.betas)
    path = section.child("betas")
    if len(raw) > MAX_DAGGER_ROUNDS:
        raise FieldError(path, f"expected at most {MAX_DAGGER_ROUNDS} rounds, got {len(raw)}")
    return tuple(check_number(b, f"{path}[{i}]", min=0.0, max=1.0) for i, b in enumerate(raw))


def _parse_train(fields: Fields) -> TrainSpec | None:
    """An absent or null ``train:`` means the checkpoint must already exist."""
    if fields.value("train", None) is None:
        return None
    section = fields.mapping("train")
    spec = TrainSpec(
        episodes=section.integer("episodes", 60, min=2, max=100_000),
        seed=section.integer("seed", 0, min=0),
        max_epochs=section.integer("max_epochs", 40, min=1, max=100_000),
        betas=_betas(section),
        round_episodes=section.integer("round_episodes", 20, min=1, max=100_000),
        chunk_rounds=section.integer("chunk_rounds", 2, min=0, max=MAX_DAGGER_ROUNDS),
        unrolled=section.boolean("unrolled", True),
        policy_head=section.string("policy_head", "cartesian", choices=("joint", "cartesian")),
        policy_view=section.string("policy_view", "egocentric", choices=("state", "egocentric")),
        evaluation_episodes=section.integer("evaluation_episodes", 20, min=1, max=100_000),
    )
    section.finish()
    return spec
