"""Issue 13's measurements: how close the imitator drives to the teacher, how often it reaches
its goals, how shared control does, and the bullet drive against the grid drive.

``scripts/bench_drive.py`` prints them; tests/test_drive_targets.py pins them on fixed seeds.
Every function takes its seeds; nothing here draws from an unseeded generator.
"""

from __future__ import annotations

import numpy as np

from learning.floor import LearnerViewFilter
from learning.ppr_learn import PPRLearner
from sim.assist import assist_trials, summarise
from sim.drive import (
    GridChair,
    ModelDriver,
    TeacherDriver,
    drive_obstacle,
    drive_segment,
    make_chair,
    obstacle_driver,
    route_segments,
    streams,
)
from sim.drive_stats import compare_obstacle, obstacle_stats
from sim.floor import floor_on_support, visited_states
from sim.maps import load_route
from sim.rollout import obstacle_protocol, pathfinding_protocol
from sim.world import GridWorld
from wheelchair_ppr.experiments.common import obstacle_learners, seed_of
from wheelchair_ppr.experiments.pathfinding import select


def _drive_data(world: GridWorld, kind: str, seed, steps: int, model=None, sim: str = "grid"):
    chair, rng = make_chair(sim, world, seed)
    try:
        drive = drive_obstacle(chair, obstacle_driver(kind, world, model, chair), rng, steps)
    finally:
        chair.close()
    drive.data.meta["states"] = drive.state_triples(world)
    return drive


def obstacle_imitation(world: GridWorld, trials: int = 5, train_steps: int = 3000, steps: int = 5000,
                       base_seed: int = 13, method: str = "ppr") -> dict:
    """Per trial k: a model (``method`` of :func:`obstacle_learners`, PPR by default) learned from
    ``train_steps`` of the protocol (seed (base, k, 0)); teacher A drives with seed (base, k, 1);
    teacher B and the model drive with seed (base, k, 2) (the same draws, so model-against-A and
    B-against-A differ by the driver only). Means over trials."""
    rows = []
    for k in range(trials):
        fit = obstacle_learners(seed_of(13, train_steps, k))[method]
        model = fit(obstacle_protocol(train_steps, np.random.default_rng([base_seed, k, 0]), world=world).data)
        a = _drive_data(world, "teacher", [base_seed, k, 1], steps)
        b = _drive_data(world, "teacher", [base_seed, k, 2], steps)
        m = _drive_data(world, "model", [base_seed, k, 2], steps, model)
        sa, sb, sm = (obstacle_stats(d.data, world) for d in (a, b, m))
        tt, tm = compare_obstacle(sa, sb), compare_obstacle(sa, sm)
        rows.append({"tt_action_tv": tt["action_tv"], "tm_action_tv": tm["action_tv"],
                     "tt_occupancy_tv": tt["occupancy_tv"], "tm_occupancy_tv": tm["occupancy_tv"],
                     "teacher_bumps": sb["bumps_per_100"], "model_bumps": sm["bumps_per_100"],
                     "teacher_approaches": sb["approaches_per_100"], "model_approaches": sm["approaches_per_100"],
                     "teacher_run_length": sb["mean_run_length"], "model_run_length": sm["mean_run_length"]})
    return {key: float(np.mean([r[key] for r in rows])) for key in rows[0]} | {"trials": trials}


def support_stats(drives) -> dict:
    """Where the runs went relative to the training data's support. ``drives``: (states per run,
    reached per run, support) triples, the support a bool per world state (the states the
    teacher acted in; each drive its own training seed's). Returns the share of runs that acted
    at a state off the support, the reach rate of the runs that never did and of those that did,
    the share of the arrivals that came after leaving it, and the median step of the first
    action off it."""
    left, hit, firsts = [], [], []
    for states, reached, support in drives:
        for st, r in zip(states, reached):
            off = ~support[np.asarray(st, dtype=np.int64)[:-1]]
            left.append(bool(off.any()))
            hit.append(bool(r))
            if off.any():
                firsts.append(int(np.argmax(off)))
    left, hit = np.array(left, dtype=bool), np.array(hit, dtype=bool)

    def rate(mask):
        return float(hit[mask].mean()) if mask.any() else None

    return {"left_support": float(left.mean()), "runs_never_left": int((~left).sum()),
            "reach_never_left": rate(~left), "reach_after_leaving": rate(left),
            "arrivals_after_leaving": float((hit & left).sum() / hit.sum()) if hit.any() else None,
            "median_first_off_support": float(np.median(firsts)) if firsts else None}


def pathfinding_reach(world: GridWorld, repetitions: int = 40, train_seeds=(101, 102, 103), runs: int = 100,
                      learners: dict | None = None, drive_seed: int = 7, greedy: bool = False,
                      segments: tuple[str, ...] | None = None) -> dict:
    """Reach rate per segment and driver: the teacher, the floor, the floor on the data's support
    (``floor-on-data``: :func:`sim.floor.floor_on_support` of each training seed's visited states)
    and each learner (name -> ``fit(data) -> learner`` with ``model_``) trained on ``repetitions``
    traversals per training seed and driving ``runs`` runs per seed (drive seed ``[drive_seed,
    i]`` for the i-th training seed, the same for every driver); also the median steps, the
    on-route fraction and, against each training seed's support, :func:`support_stats`."""
    from sim.drive_stats import pathfinding_stats

    learners = learners if learners is not None else {"ppr": lambda d: PPRLearner().fit(d)}
    route = load_route(world.map, world.map.path)
    trains = {seed: pathfinding_protocol(repetitions, seed, world, route) for seed in train_seeds}
    out: dict = {}
    for segment in route_segments(world, route):
        if segments is not None and segment.name not in segments:
            continue
        supports = []
        for seed in train_seeds:
            names = trains[seed].data.meta["segments"]
            supports.append(visited_states([st for st, n in zip(trains[seed].states, names) if n == segment.name],
                                           world.n_states))
        drivers = {"teacher": [(TeacherDriver(segment.teacher), 0)],
                   "floor": [(ModelDriver(segment.floor), i) for i in range(len(train_seeds))],
                   "floor-on-data": [(ModelDriver(floor_on_support(segment.floor, segment.world_of, supports[i])), i)
                                     for i in range(len(train_seeds))],
                   "floor-on-data-world": [(ModelDriver(floor_on_support(segment.floor, segment.world_of, supports[i],
                                                                         world=True)), i)
                                           for i in range(len(train_seeds))]}
        for name, fit in learners.items():
            drivers[name] = [(ModelDriver(fit(select(trains[seed].data, segment.name)).model_), i)
                             for i, seed in enumerate(train_seeds)]
        per: dict = {}
        for kind, jobs in drivers.items():
            reached, lengths, on, where = [], [], [], []
            for driver, i in jobs:
                chair, rng = make_chair("grid", world, [drive_seed, i])
                drive = drive_segment(chair, driver, segment, rng, runs, greedy=greedy)
                drive.data.meta["states"] = drive.state_triples(world)
                drive.data.meta["reached"] = drive.reached
                stats = pathfinding_stats(drive.data, world, route)[segment.name]
                reached.append(stats["reach_rate"])
                on.append(stats["on_route_fraction"])
                lengths += [len(e) for e, r in zip(drive.data.episodes, drive.reached) if r]
                where.append((drive.states, drive.reached, supports[i]))
            per[kind] = {"reach_rate": float(np.mean(reached)), "on_route_fraction": float(np.mean(on)),
                         "median_steps_to_goal": float(np.median(lengths)) if lengths else None, **support_stats(where)}
        out[segment.name] = per
    return out


def pathfinding_rmsd(repetitions: int = 40, trials: int = 4, learners: dict | None = None) -> dict:
    """Figure 7's protocol at one size (:func:`wheelchair_ppr.experiments.pathfinding.segment_scores`,
    trials 0 .. ``trials`` - 1): RMSD per segment of each learner (per-segment model, as ``drive``
    uses) and of the floor, mean and standard error over trials, on the default world."""
    from wheelchair_ppr.experiments.pathfinding import segment_scores

    learners = learners if learners is not None else {"ppr": lambda d: PPRLearner().fit(d)}
    fits = {method: (lambda d, name, seed, fit=fit: fit(d).model_) for method, fit in learners.items()}
    scores: dict = {}
    for trial in range(trials):
        for name, method, _, score in segment_scores(repetitions, trial, fits):
            scores.setdefault(name, {}).setdefault(method, []).append(score)
    return {name: {m: {"mean": float(np.mean(v)), "se": float(np.std(v) / np.sqrt(len(v)))} for m, v in per.items()}
            for name, per in scores.items()}


class _OwnActionFloor(LearnerViewFilter):
    """The floor filter that takes its own action as an intervention: after (o, a) the belief is
    conditioned on o and moved by the world's transitions, without the teacher's Psi^L(a) factor
    (which is evidence about the hidden state only when the teacher, who sees the state, chose a).
    A measurement of what the self-conditioning of eq. 4-style updates costs a driver, not a
    learner: a PPR has no such split."""

    def update(self, observation: int, action: int) -> None:
        self.belief = np.asarray(self._transposed[action] @ self._conditioned(observation)).ravel()


def own_action_floor_reach(world: GridWorld, runs: int = 100, seeds=(0, 1, 2), drive_seed: int = 7) -> dict:
    """Reach rate per route segment of :class:`_OwnActionFloor` (same runs as the floor's in
    :func:`pathfinding_reach`)."""
    route = load_route(world.map, world.map.path)
    out = {}
    for segment in route_segments(world, route):
        f = segment.floor
        floor = _OwnActionFloor(f.observations, f.actions, f.transitions, f.policy, f.observation, f.initial)
        rates = []
        for i in range(len(seeds)):
            chair, rng = make_chair("grid", world, [drive_seed, i])
            rates.append(np.mean(drive_segment(chair, ModelDriver(floor), segment, rng, runs).reached))
        out[segment.name] = float(np.mean(rates))
    return out


def shared_control(world: GridWorld, seeds: int = 200, train_steps: int = 3000, takeover: str = "drive",
                   rho: float = 0.02, base_seed: int = 13, prior=(0.5, 0.5), models=None) -> dict:
    """PPR models of the normal and the abnormal user (``train_steps`` each), then ``seeds`` runs."""
    if models is None:
        models = (PPRLearner().fit(obstacle_protocol(train_steps, np.random.default_rng([base_seed, 0]), world=world).data).model_,
                  PPRLearner().fit(obstacle_protocol(train_steps, np.random.default_rng([base_seed, 1]), abnormal=True,
                                                     world=world).data).model_)
    normal, abnormal = models
    rows = assist_trials(GridChair(world), normal, abnormal, [(base_seed, 2, i) for i in range(seeds)], takeover, rho,
                         prior=prior)
    return summarise(rows)


def bullet_agreement(world: GridWorld, model, steps: int = 1000, seed: int = 0) -> dict:
    """The model drives ``steps`` steps in the grid and, with ideal sensors, in the bullet chair,
    from the same seed: the share of steps with the same action and the same state after it."""
    grid = _drive_data(world, "model", seed, steps, model, "grid")
    bullet = _drive_data(world, "model", seed, steps, model, "bullet")
    ga = np.concatenate([e[:, 1] for e in grid.data.episodes])
    ba = np.concatenate([e[:, 1] for e in bullet.data.episodes])
    gs = np.concatenate([s[1:] for s in grid.states])
    bs = np.concatenate([s[1:] for s in bullet.states])
    return {"steps": steps, "action_agreement": float(np.mean(ga == ba)), "state_agreement": float(np.mean(gs == bs)),
            "first_difference": int(np.argmax((ga != ba) | (gs != bs))) if np.any((ga != ba) | (gs != bs)) else None}


__all__ = ["obstacle_imitation", "pathfinding_reach", "pathfinding_rmsd", "support_stats", "own_action_floor_reach", "shared_control", "bullet_agreement",
           "streams"]
