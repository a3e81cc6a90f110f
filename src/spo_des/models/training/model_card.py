"""What a trained checkpoint is good for: open-loop error against horizon, closed-loop success.

Open-loop error is measured the way a chunk is used (design.md §3.5): from a start state of
a held-out episode, the learned policy and world model roll out ŝ_1..ŝ_K and
â_1..â_K; the true world is set to the same start state and executes â_1..â_K
blind; the error at step k is ŝ_{k+1} − s_{k+1}. It is reported per state component
in physical units (RMS), and whitened with the checkpoint's W as the verifier sees it
(``e = sqrt(Σ w_i Δ_i²)``), with the share of rollouts that stay inside the task's ε
for every step up to k — the hit prefix an ε-tube would let run.

Closed loop: the learned policy alone drives the true world at zero delay on fresh
scenes, which says how often the policy can do the task at all.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from scipy.stats import binomtest

from spo_des.models.protocols import FloatArray, Policy, WorldModel
from spo_des.robot import World

HORIZON = 10
PERCENTILE = 95
#: Below this whitened RMS a component is left out of the figure (static bodies).
STATIC_ERROR = 1e-9


def rollout_states(
    policy: Policy, world_model: WorldModel, starts: FloatArray, horizon: int
) -> tuple[FloatArray, FloatArray]:
    """Predicted states ``[horizon+1, M, d_s]`` and actions ``[horizon, M, d_a]``, batched."""
    states, actions = [np.asarray(starts, dtype=np.float64)], []
    for _ in range(horizon):
        action = policy.act(states[-1])
        actions.append(action)
        states.append(world_model.step(states[-1], action))
    return np.asarray(states), np.asarray(actions)


def true_states(
    world: World, starts: FloatArray, actions: FloatArray, touched: np.ndarray | None = None
) -> FloatArray:
    """The real world's states ``[horizon+1, M, d_s]`` when it runs the actions blind;
    given ``touched`` (``[M]`` booleans), each start's is set where its window touches an
    object (``World.touches_object`` after any step)."""
    out = np.empty((actions.shape[0] + 1, *starts.shape))
    out[0] = starts
    for i, start in enumerate(starts):
        world.set_state(start)
        for k in range(actions.shape[0]):
            world.apply(actions[k, i])
            world.step()
            out[k + 1, i] = world.state()
            if touched is not None:
                touched[i] |= world.touches_object()
    return out


def open_loop_error(
    policy: Policy,
    world_model: WorldModel,
    world: World,
    starts: FloatArray,
    weights: FloatArray,
    epsilon: float,
    horizon: int = HORIZON,
) -> dict[str, Any]:
    """Error of the rollout against the truth at k = 1…horizon (see the module docstring)."""
    predicted, actions = rollout_states(policy, world_model, starts, horizon)
    error = (predicted - true_states(world, starts, actions))[1:]  # [K, M, d_s]
    whitened = np.sqrt((weights * error**2).sum(axis=2))  # [K, M]
    inside = np.cumprod(whitened <= epsilon, axis=0).mean(axis=1)
    components: dict[str, dict[str, list[float]]] = {}
    for name, sl in world.task.components().items():
        part = error[:, :, sl]
        components[name] = {
            "rms": np.sqrt((part**2).mean(axis=(1, 2))).tolist(),
            "whitened_rms": np.sqrt((weights[sl] * part**2).sum(axis=2).mean(axis=1)).tolist(),
        }
    return {
        "horizon": list(range(1, horizon + 1)),
        "starts": int(starts.shape[0]),
        "epsilon": float(epsilon),
        "whitened_median": np.median(whitened, axis=1).tolist(),
        "whitened_p95": np.percentile(whitened, PERCENTILE, axis=1).tolist(),
        "inside_tube_share": inside.tolist(),
        "components": components,
    }


def wilson_interval(successes: int, trials: int) -> tuple[float, float]:
    """The 95% Wilson score interval of a binomial success share (scipy's binomtest);
    (0, 1) with no trials."""
    if trials == 0:
        return 0.0, 1.0
    interval = binomtest(successes, trials).proportion_ci(confidence_level=0.95, method="wilson")
    return float(interval.low), float(interval.high)


def closed_loop_success(
    policy: Policy,
    world: World,
    *,
    episodes: int,
    seed: int,
    max_ticks: int,
    progress: Callable[[int], Any] | None = None,
) -> dict[str, Any]:
    """The learned policy alone on ``episodes`` fresh scenes, zero delay, no drift.

    ``subgoals_done`` is the task's stage at the end (for put_groceries_in_cupboard,
    the items inside); its mean comes with a normal-approximation 95% interval.
    """
    successes, subgoals, ticks = [], [], []
    for child in np.random.SeedSequence(seed).spawn(episodes):
        done, stage, tick = closed_loop_scene(world, policy, child, max_ticks)
        successes.append(done)
        subgoals.append(stage)
        ticks.append(tick)
        if progress:
            progress(1)
    stages = np.asarray(subgoals, dtype=np.float64)
    half = 1.96 * stages.std(ddof=1) / np.sqrt(episodes) if episodes > 1 else float("nan")
    return {
        "episodes": episodes,
        "seed": seed,
        "max_ticks": max_ticks,
        "success_rate": float(np.mean(successes)),
        "successes": int(sum(successes)),
        "success_wilson95": list(wilson_interval(int(sum(successes)), episodes)),
        "subgoals_mean": float(stages.mean()),
        "subgoals_ci95": [float(stages.mean() - half), float(stages.mean() + half)],
        "subgoals_done": subgoals,
        "ticks": ticks,
    }


def closed_loop_scene(
    world: World, policy: Policy, child: np.random.SeedSequence, max_ticks: int
) -> tuple[bool, int, int]:
    """One scene: (finished, sub-goals done, ticks run), the policy alone from its reset."""
    task = world.task
    world.reset(np.random.Generator(np.random.PCG64(child)))
    done, stage, tick = False, 0, 0
    for tick in range(max_ticks):  # noqa: B007 - the tick count is reported
        done, stage = task.evaluate(world.state())
        if done:
            break
        world.apply(policy.act(world.state()[None, :])[0])
        world.step()
    return bool(done), int(stage), int(tick)


def plot_open_loop(error: dict[str, Any], path: Path, title: str) -> None:
    """Whitened error (median, p95, ε) and each component's whitened RMS against k."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    k = error["horizon"]
    fig, (left, right) = plt.subplots(1, 2, figsize=(11, 4.2), constrained_layout=True)
    left.plot(k, error["whitened_median"], marker="o", label="median e_k")
    left.plot(k, error["whitened_p95"], marker="s", label=f"p{PERCENTILE} e_k")
    left.axhline(error["epsilon"], color="k", linestyle="--", label=f"ε = {error['epsilon']:g}")
    left.set(xlabel="horizon k (ticks)", ylabel="whitened error e_k", yscale="log")
    twin = left.twinx()
    twin.plot(k, error["inside_tube_share"], color="tab:green", marker=".", label="inside ε")
    twin.set(ylabel="share of rollouts inside ε up to k", ylim=(0, 1.05))
    lines = left.get_legend_handles_labels()
    extra = twin.get_legend_handles_labels()
    left.legend(lines[0] + extra[0], lines[1] + extra[1], loc="upper left", fontsize="small")
    static = []
    for name, values in error["components"].items():
        if max(values["whitened_rms"]) < STATIC_ERROR:
            static.append(name)  # a fixed body: exact up to rounding, nothing to plot
            continue
        right.plot(k, values["whitened_rms"], marker=".", label=name)
    right.set(xlabel="horizon k (ticks)", ylabel="whitened RMS per component", yscale="log")
    right.legend(fontsize="small", ncol=2, title=f"exact: {', '.join(static)}" if static else None,
                 title_fontsize="x-small")  # fmt: skip
    fig.suptitle(title)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
