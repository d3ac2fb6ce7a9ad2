"""Figures 5 and 6 (paper section 6.2): telling the normal teacher from the abnormal one.

Figure 5: the classification error of 100-step scenarios by the final belief of the two-state
behaviour filter. Figure 6: the belief along a 200-step sequence that is abnormal from step 75 to
125, with the detection delay, false alarms and recovery.
"""

from __future__ import annotations

from collections import defaultdict

import numpy as np

from learning.anomaly import BehaviourFilter, alarms, classify, detection_delay
from sim.rollout import cut, obstacle_protocol, reactive_stream
from sim.teachers import obstacle_teacher
from sim.world import GridWorld
from wheelchair_ppr.experiments.common import (
    Figure,
    Plan,
    default_world,
    grid_tasks,
    obstacle_learners,
    rng,
    row,
    seed_of,
    teacher_models,
)
from wheelchair_ppr.experiments.plots import STYLE, curve_plot
from wheelchair_ppr.experiments.tables import cell, summarise
from wheelchair_ppr.plotting import new_figure, save_figure

RHO = 0.02
FULL5, QUICK5 = Plan((30, 60, 120, 300, 600, 1200, 3000), 20), Plan((60, 300, 1200), 3)
FULL6, QUICK6 = Plan((3000,), 20), Plan((1200,), 4)


def scenario(world: GridWorld, pieces: list[tuple[bool, int]], g: np.random.Generator) -> list[np.ndarray]:
    """One stream from a random state through stretches of (abnormal?, steps), cut every 3 steps."""
    normal, abnormal = obstacle_teacher(world).psi, obstacle_teacher(world, True).psi
    obs_table = world.observations["obstacle"]
    start, parts = None, []
    for is_abnormal, steps in pieces:
        o, a, s = reactive_stream(world, abnormal if is_abnormal else normal, obs_table, steps, g, start=start)
        parts.append(np.stack([o, a], axis=1))
        start = int(s[-1])
    stream = np.concatenate(parts)
    return [stream[sl] for sl in cut(len(stream), 3)]


def anomaly_models(world, size: int, seed: int, methods=("ppr", "fsc")) -> dict:
    """method -> (normal model, abnormal model), each learned from ``size`` steps; plus the teacher."""
    learners = obstacle_learners(seed)
    normal_data = obstacle_protocol(size, rng(seed, 0), world=world).data
    abnormal_data = obstacle_protocol(size, rng(seed, 2), abnormal=True, world=world).data
    out = {m: (learners[m](normal_data), learners[m](abnormal_data)) for m in methods}
    out["teacher"] = teacher_models(world)
    return out


def classification_trial(task: tuple[int, int]) -> list[dict]:
    """Figure 5: error rate over 10 normal and 10 abnormal 100-step scenarios, by the final belief."""
    size, trial = task
    world = default_world()
    seed = seed_of(5, size, trial)
    g = rng(seed, 1)
    scenarios = [(is_abnormal, scenario(world, [(is_abnormal, 100)], g)) for is_abnormal in [False] * 10 + [True] * 10]
    out = []
    for method, (normal, abnormal) in anomaly_models(world, size, seed).items():
        f = BehaviourFilter(normal, abnormal, rho=RHO)
        errors = sum(classify(f.run(eps)) != int(is_abnormal) for is_abnormal, eps in scenarios)
        out.append(row(5, method, size, trial, seed, "error_rate", errors / len(scenarios)))
    return out


ONSET, END, LENGTH = 75, 125, 200


def sequence_trial(task: tuple[int, int]) -> list[dict]:
    """Figure 6: the belief in normal along 200 steps, abnormal from step 75 to 125."""
    size, trial = task
    world = default_world()
    seed = seed_of(6, size, trial)
    episodes = scenario(world, [(False, ONSET), (True, END - ONSET), (False, LENGTH - END)], rng(seed, 1))
    out = []
    for method, (normal, abnormal) in anomaly_models(world, size, seed).items():
        beliefs = BehaviourFilter(normal, abnormal, rho=RHO).run(episodes)
        delay = detection_delay(beliefs, ONSET)
        false = [i for i in alarms(beliefs) if i < ONSET or i >= END]
        back = np.nonzero(beliefs[END:, 0] > 0.9)[0]
        out.append(row(6, method, size, trial, seed, "detection_delay", delay))
        out.append(row(6, method, size, trial, seed, "false_alarm", bool(false)))
        out.append(row(6, method, size, trial, seed, "recovery_steps", back[0] if len(back) else None))
        out.extend(row(6, method, size, trial, seed, f"p_normal_{i:03d}", b) for i, b in enumerate(beliefs[:, 0]))
    return out


def plot5(rows, path) -> None:
    curve_plot(rows, "error_rate", path, "Figure 5: anomaly classification error (10 normal + 10 abnormal scenarios)",
               "error rate", logy=False, order=["ppr", "fsc", "teacher"])


def plot6(rows, path) -> None:
    fig, ax = new_figure(7, 4.5)
    per = defaultdict(lambda: defaultdict(list))
    for r in rows:
        if r["metric"].startswith("p_normal_"):
            per[r["method"]][int(r["metric"][-3:])].append(r["value"])
    for method in ("ppr", "fsc", "teacher"):
        if method not in per:
            continue
        colour, line, label = STYLE[method]
        steps = sorted(per[method])
        mean = np.array([np.mean(per[method][i]) for i in steps])
        se = np.array([np.std(per[method][i], ddof=1) / np.sqrt(len(per[method][i])) if len(per[method][i]) > 1 else 0
                       for i in steps])
        ax.plot(steps, mean, line, color=colour, label=label)
        ax.fill_between(steps, mean - se, mean + se, color=colour, alpha=0.15)
    ax.axvspan(ONSET, END, color="#ffcc99", alpha=0.35, label="abnormal behaviour (steps 75-125)")
    ax.axhline(0.5, color="#555555", linewidth=0.6, linestyle=":")
    ax.set_ylim(0, 1.02)
    ax.set_xlabel("step")
    ax.set_ylabel("belief in normal behaviour")
    ax.set_title("Figure 6: detecting an abnormal stretch (mean over trials)")
    ax.legend(fontsize=7, loc="lower left")
    save_figure(fig, path)


def table5(rows) -> list[str]:
    e = summarise(rows, "error_rate")
    sizes = sorted({p[0] for pts in e.values() for p in pts})
    out = ["| steps | PPR error | FSC error | true teacher's models error |", "|---|---|---|---|"]
    for s in sizes:
        out.append(f"| {s} | {cell(e, 'ppr', s)} | {cell(e, 'fsc', s)} | {cell(e, 'teacher', s)} |")
    return out


def table6(rows) -> list[str]:
    out = ["| method | median detection delay | trials with no false alarm | median steps back above 0.9 | back within 40 steps |",
           "|---|---|---|---|---|"]
    for method in ("ppr", "fsc", "teacher"):
        def get(metric, method=method):
            return np.array([r["value"] for r in rows if r["method"] == method and r["metric"] == metric])

        delay, false, back = get("detection_delay"), get("false_alarm"), get("recovery_steps")
        if not len(delay):
            continue
        back_ok = np.mean(np.nan_to_num(back, nan=1e9) <= 40)
        out.append(f"| {method} | {np.nanmedian(delay):.0f} | {np.mean(false == 0):.0%} | {np.nanmedian(back):.0f} | {back_ok:.0%} |")
    return out


FIGURE5 = Figure("5", "Figure 5: anomaly classification error", FULL5, QUICK5, plot5, table5,
                 tasks=grid_tasks, trial=classification_trial, cost=lambda task: task[0] / 300,
                 seed=lambda task: seed_of(5, *task))
FIGURE6 = Figure("6", "Figure 6: abnormal stretch in a 200-step sequence", FULL6, QUICK6, plot6, table6,
                 tasks=grid_tasks, trial=sequence_trial, cost=lambda task: task[0] / 300,
                 seed=lambda task: seed_of(6, *task))
