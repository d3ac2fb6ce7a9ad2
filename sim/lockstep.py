"""Lockstep validation: the bullet world, discretised, against the ideal grid abstraction.

Both worlds start from the same state and receive the same actions and the same actuator-fault
draws. After every primitive the discrete state and the three observations of each world are
compared. When the states disagree the disagreement is recorded (with the chair's pose) and the
chair is put back on the grid's state, so that one fault counts once instead of desynchronising
the rest of the run.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from sim.bullet.twin import BulletTwin
from sim.core import ACTION_NAMES
from sim.world import OBSERVATION_MODELS, OBSERVATION_SIZES, GridWorld


@dataclass
class LockstepRun:
    """Everything the report is made of, per step."""

    world: GridWorld
    actions: np.ndarray
    success: np.ndarray
    grid_states: np.ndarray  # (N + 1,) state indices, before each step and after the last
    bullet_states: np.ndarray  # (N + 1, 3) the bullet's discrete state read from its pose
    grid_obs: dict  # model -> (N + 1,)
    bullet_obs: dict  # model -> (N + 1,)
    poses: np.ndarray  # (N + 1, 3)
    durations: np.ndarray  # (N,) simulated seconds of each primitive
    outcomes: list  # (N,) moved / fault / refused / timeout
    grid_blocked: np.ndarray  # (N,) the grid's forward was blocked at the step


def run_lockstep(world: GridWorld, twin: BulletTwin, steps: int, rng: np.random.Generator,
                 policy: str = "random", progress: Callable[[int], None] | None = None) -> LockstepRun:
    """Drive both worlds ``steps`` primitives. ``policy`` "random" draws uniform actions (every
    transition gets exercised); "teacher" lets the obstacle teacher act on the grid's observation."""
    from sim.teachers import draw, obstacle_teacher

    table = obstacle_teacher(world).psi if policy == "teacher" else np.full((3, 3), 1 / 3)
    s = int(rng.integers(world.n_states))
    twin.place(*world.state_tuple(s))
    n = steps
    actions = np.zeros(n, np.int64)
    success = np.zeros(n, bool)
    grid_states = np.zeros(n + 1, np.int64)
    bullet_states = np.zeros((n + 1, 3), np.int64)
    poses = np.zeros((n + 1, 3))
    grid_obs = {m: np.zeros(n + 1, np.int64) for m in OBSERVATION_MODELS}
    bullet_obs = {m: np.zeros(n + 1, np.int64) for m in OBSERVATION_MODELS}
    durations = np.zeros(n)
    outcomes = []
    blocked = np.zeros(n, bool)

    def record(i: int) -> None:
        grid_states[i] = s
        bullet_states[i] = twin.state()
        poses[i] = twin.pose()
        for m in OBSERVATION_MODELS:
            grid_obs[m][i] = world.observations[m][s]
            bullet_obs[m][i] = twin.observe(m)

    record(0)
    for i in range(n):
        a = draw(table[world.observations["obstacle"][s]], rng.random())
        ok = bool(rng.random() < world.success_prob)
        actions[i], success[i], blocked[i] = a, ok, world.blocked[s] and a == 0
        outcome = twin.act(a, ok)
        durations[i] = outcome.sim_time
        outcomes.append(outcome.outcome)
        s = world.step_outcome(s, a, ok)
        record(i + 1)
        if tuple(bullet_states[i + 1]) != world.state_tuple(s):
            twin.place(*world.state_tuple(s))  # resynchronise: the next step starts from the grid's state
        if progress is not None:
            progress(1)
    return LockstepRun(world, actions, success, grid_states, bullet_states, grid_obs, bullet_obs, poses,
                       durations, outcomes, blocked)


def confusion(grid: np.ndarray, bullet: np.ndarray, size: int) -> dict:
    """Counts of (grid id, bullet id); dense for small models, the non-zero cells for neighbours."""
    if size <= 16:
        m = np.zeros((size, size), np.int64)
        np.add.at(m, (grid, bullet), 1)
        return {"rows": "grid", "columns": "bullet", "matrix": m.tolist()}
    counts = Counter(zip(grid.tolist(), bullet.tolist()))
    return {"rows": "grid", "columns": "bullet",
            "cells": [[g, b, c] for (g, b), c in sorted(counts.items())]}


def transition_test(run: LockstepRun) -> dict:
    """Per action: how often the bullet world moved (changed its discrete state) against the
    grid's exact probability (success_prob where the action has an effect, 0 where forward is
    blocked), with an exact two-sided binomial test."""
    moved = np.any(run.bullet_states[1:] != run.bullet_states[:-1], axis=1)
    p = run.world.success_prob
    out = {}
    for a, name in enumerate(ACTION_NAMES):
        for label, mask in (("effective", (run.actions == a) & ~run.grid_blocked),
                            ("blocked", (run.actions == a) & run.grid_blocked)):
            trials = int(mask.sum())
            if trials == 0:
                continue
            k = int(moved[mask].sum())
            expected = p if label == "effective" else 0.0
            if 0.0 < expected < 1.0:
                from scipy.stats import binomtest  # scipy.stats costs ~0.5 s of import; only here

                pvalue = float(binomtest(k, trials, expected).pvalue)
            else:
                pvalue = 1.0 if k == round(expected * trials) else 0.0
            out[f"{name}/{label}"] = {"trials": trials, "moved": k, "frequency": k / trials,
                                      "grid_probability": expected, "p_value": pvalue}
    return out


def durations_summary(run: LockstepRun) -> dict:
    out = {}
    outcomes = np.array(run.outcomes)
    for a, name in enumerate(ACTION_NAMES):
        d = run.durations[(run.actions == a) & (outcomes == "moved")]
        if len(d):
            q = np.percentile(d, [0, 5, 50, 95, 100])
            out[name] = {"count": int(len(d)), "mean_s": float(d.mean()), "min_s": float(q[0]),
                         "p5_s": float(q[1]), "median_s": float(q[2]), "p95_s": float(q[3]), "max_s": float(q[4])}
    out["outcomes"] = dict(Counter(run.outcomes))
    return out


def report(run: LockstepRun, noise: str, map_path: str) -> dict:
    """The JSON report of docs/spec.md section 7, and more."""
    world = run.world
    grid_tuples = np.array([world.state_tuple(s) for s in run.grid_states])
    state_ok = np.all(grid_tuples == run.bullet_states, axis=1)[1:]
    obs_ok = {m: (run.grid_obs[m] == run.bullet_obs[m]) for m in OBSERVATION_MODELS}
    disagreements = []
    for i in range(len(run.grid_states)):
        bad = [m for m in OBSERVATION_MODELS if not obs_ok[m][i]]
        if (i > 0 and not state_ok[i - 1]) or bad:
            disagreements.append({
                "step": i, "after_action": ACTION_NAMES[run.actions[i - 1]] if i else None,
                "grid_state": grid_tuples[i].tolist(), "bullet_state": run.bullet_states[i].tolist(),
                "pose": [round(float(v), 5) for v in run.poses[i]],
                "observations": {m: {"grid": int(run.grid_obs[m][i]), "bullet": int(run.bullet_obs[m][i])} for m in bad},
            })
    n = len(run.actions)
    return {
        "steps": n,
        "map": map_path,
        "noise": noise,
        "state_agreement": float(state_ok.mean()) if n else 1.0,
        "observation_agreement": {m: float(obs_ok[m][1:].mean()) if n else 1.0 for m in OBSERVATION_MODELS},
        "disagreements": disagreements,
        "confusion": {m: confusion(run.grid_obs[m][1:], run.bullet_obs[m][1:], OBSERVATION_SIZES[m])
                      for m in OBSERVATION_MODELS},
        "transitions": transition_test(run),
        "durations": durations_summary(run),
        "per_step": {
            "action": run.actions.tolist(),
            "fault": (~run.success).astype(int).tolist(),
            "state_agrees": state_ok.astype(int).tolist(),
            "observation_agrees": {m: obs_ok[m][1:].astype(int).tolist() for m in OBSERVATION_MODELS},
            "duration_s": [round(float(d), 4) for d in run.durations],
        },
    }
