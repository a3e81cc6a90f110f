"""spo_uncertain: K sized from the model's predicted spread (design.md §3.12)."""

import numpy as np
import pytest
from helpers import ROOT, run, scenario

from spo_des.cli import main as cli_main
from spo_des.models.runtime.prediction_noise import PredictionNoise
from spo_des.strategies.uncertain import bound_factor, trusted_horizon


def test_the_bound_covers_a_gaussian_error_of_that_rms_with_the_asked_probability():
    """c·σ with c = √(χ²_{d,q}/d): the share of Gaussian errors of RMS σ (in a weighted
    distance) below it is q, measured on 200 000 seeded draws."""
    rng = np.random.default_rng(7)
    d, sigma = 20, 3.0
    weights = rng.uniform(0.5, 4.0, d)
    draws = rng.standard_normal((200_000, d)) * sigma / np.sqrt(weights * d)
    e = np.sqrt((draws**2 * weights).sum(axis=1))
    assert np.sqrt(np.mean(e**2)) == pytest.approx(sigma, rel=0.01)
    for q in (0.5, 0.9, 0.95, 0.99):
        assert np.mean(e <= bound_factor(q, d) * sigma) == pytest.approx(q, abs=0.003)


def test_the_degraded_oracles_spread_is_the_rms_of_the_error_it_draws():
    """Its reported spread is what ``perturb`` adds: √k·size for a random walk after k
    steps, size for a constant error, nothing for the observation itself."""
    d, size = 12, 2.5
    weights = np.linspace(0.5, 3.0, d)
    steps = [0, 1, 2, 4, 9]
    for growth, expected in (("random_walk", size * np.sqrt(steps)),
                             ("constant", np.where(np.array(steps) > 0, size, 0.0))):  # fmt: skip
        noise = PredictionNoise(np.random.default_rng(3), weights, size=size, growth=growth)
        np.testing.assert_allclose(noise.spread(steps), expected)
        states = np.zeros((len(steps), d))
        drawn = np.array([noise.perturb(states, steps) for _ in range(4000)])
        rms = np.sqrt((drawn**2 * weights).sum(axis=2).mean(axis=0))
        np.testing.assert_allclose(rms, expected, rtol=0.05, atol=1e-12)


def test_the_trusted_horizon_is_the_longest_prefix_inside_the_tube():
    spread = np.sqrt(np.arange(10)) * 2.0  # 0, 2, 2.83, 3.46, 4, ...
    assert trusted_horizon(spread, 1.0, 4.0, 2) == 5  # states 0..4 have σ ≤ 4
    assert trusted_horizon(spread, 1.0, 100.0, 2) == 10  # all of them: K_max
    assert trusted_horizon(spread, 10.0, 4.0, 2) == 2  # none beyond the first: K_min
    assert trusted_horizon(np.zeros(10), 1.2, 1.0, 2) == 10


DOCUMENT = {
    "task": "stack_blocks",
    "control": {"rate_hz": 50, "max_steps": 60, "time_limit_s": 6},
    "network": {"uplink": "delay 30ms 3ms", "downlink": "delay 30ms 3ms"},
    "model": {"kind": "oracle", "prediction_noise": {"size": 0, "growth": "random_walk"}},
    "edge": {"epsilon_base": 4.0},
    "strategies": {"spo_uncertain": {"k_min": 2, "k_max": 10}},
    "replicates": 1,
}


def _horizons(size: float) -> list[int]:
    noise = {"size": size, "growth": "random_walk"}
    document = {**DOCUMENT, "model": {"kind": "oracle", "prediction_noise": noise}}
    result = run(scenario(document), "spo_uncertain")
    row = result.row
    assert row["pred_generated"] == row["pred_executed"] + row["pred_discarded"]
    sent = result.ticks.column("request_sent").to_pylist()
    horizons = result.ticks.column("horizon_k").to_pylist()
    return [k for k, s in zip(horizons, sent, strict=True) if s]


def test_the_chosen_horizon_falls_as_the_models_error_grows():
    """On real episodes with the degraded oracle: with no error every request after the
    first asks for K_max; with an error of 2 W units a step, σ_j = 2√(m + j) for a chunk
    whose first state is m ≥ 0 model steps out (the hold's rollout), so with c ≈ 1.17
    (q 0.95, stack's d = 46) at most the states j ≤ 2 stay inside ε = 4: K ≤ 3."""
    exact = _horizons(0.0)
    assert len(exact) >= 3 and set(exact[1:]) == {10}
    noisy = _horizons(2.0)
    bound = trusted_horizon(2.0 * np.sqrt(np.arange(10)), bound_factor(0.95, 46), 4.0, 2)
    assert bound == 3
    assert len(noisy) >= 3 and set(noisy[1:]) <= {2, 3}


def test_live_mode_refuses_it(capsys):
    """The live wire carries no spread: refused before any episode, naming the field."""
    scenario_file = str(ROOT / "scenarios" / "live_check.yaml")
    overrides = ["--set", "strategies={spo_uncertain: {}}", "--set", "report=null"]
    code = cli_main(["live", scenario_file, *overrides, "--serve-local"])
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "strategies.spo_uncertain" in err[0] and "live wire" in err[0]
