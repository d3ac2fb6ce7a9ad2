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
    drive_obstacle,
    drive_segment,
    make_chair,
    obstacle_driver,
    route_segments,
    segment_driver,
    streams,
)
from sim.drive_stats import compare_obstacle, obstacle_stats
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


def pathfinding_reach(world: GridWorld, repetitions: int = 40, train_seeds=(101, 102, 103), runs: int = 100,
                      learners: dict | None = None, drive_seed: int = 7) -> dict:
    """Reach rate per segment and driver: the teacher and the floor, and each learner (name ->
    ``fit(data) -> learner`` with ``model_``) trained on ``repetitions`` traversals per training
    seed and driving ``runs`` runs per seed; also the median steps and the on-route fraction."""
    from sim.drive_stats import pathfinding_stats

    learners = learners if learners is not None else {"ppr": lambda d: PPRLearner().fit(d)}
    route = load_route(world.map, world.map.path)
    segments = route_segments(world, route)
    trains = {seed: pathfinding_protocol(repetitions, seed, world, route).data for seed in train_seeds}
    out: dict = {}
    for segment in segments:
        per: dict = {}
        drives = {"teacher": [(None, [drive_seed, 0])], "floor": [(None, [drive_seed, i]) for i in range(len(train_seeds))]}
        for name, fit in learners.items():
            drives[name] = [(fit(select(trains[seed], segment.name)).model_, [drive_seed, i])
                            for i, seed in enumerate(train_seeds)]
        for kind, jobs in drives.items():
            reached, lengths, on = [], [], []
            for model, seed in jobs:
                chair, rng = make_chair("grid", world, seed)
                drive = drive_segment(chair, segment_driver("model" if model is not None else kind, segment, model),
                                      segment, rng, runs)
                drive.data.meta["states"] = drive.state_triples(world)
                drive.data.meta["reached"] = drive.reached
                stats = pathfinding_stats(drive.data, world, route)[segment.name]
                reached.append(stats["reach_rate"])
                on.append(stats["on_route_fraction"])
                lengths += [len(e) for e, r in zip(drive.data.episodes, drive.reached) if r]
            per[kind] = {"reach_rate": float(np.mean(reached)), "on_route_fraction": float(np.mean(on)),
                         "median_steps_to_goal": float(np.median(lengths)) if lengths else None}
        out[segment.name] = per
    return out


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


__all__ = ["obstacle_imitation", "pathfinding_reach", "own_action_floor_reach", "shared_control", "bullet_agreement",
           "streams"]
