"""The pathfinding floor: the learner-view controller C^L (paper section 5.3) of each route segment.

``sim`` supplies the arrays (the world's transitions, each segment's teacher, what the learner
sees) and :mod:`learning.floor` builds C^L and its filter from them. A segment's reset
distribution is exact: A with the route's start heading; each later segment starts where the last
one arrived, computed by absorbing the previous segment's chain in its goal cell.

With a calibrated sensor model (:mod:`sim.sensor_model`) the obstacle task has a floor too
(:func:`sensor_floor`): the teacher acts on the true observation, the learner sees the chair's
noisy reading.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import sparse

from learning.floor import (
    JointModel,
    LearnerViewFilter,
    arrival,
    joint_model,
    mixture_filter,
    reachable,
    stream_predictions,
)
from learning.metrics import kl_of, rmsd_of
from sim.core import ACTION_NAMES, N_HEADINGS, Action
from sim.maps import Route
from sim.rollout import pathfinding_observations, segment_teachers
from sim.teachers import FSCTeacher, RouteTeacher, obstacle_teacher
from sim.world import GridWorld, observation_names


@dataclass
class SegmentModel:
    name: str
    filter: LearnerViewFilter
    goal_states: np.ndarray  # joint states in the segment's goal cell
    world_of: np.ndarray  # joint state -> world state
    teacher_states: int  # controller states of the teacher (1 for the memoryless route teacher)

    def reachable(self) -> np.ndarray:
        """Joint states the segment can visit before it arrives (the goal cell ends it)."""
        f = self.filter
        goal = np.zeros(len(f.initial), dtype=bool)
        goal[self.goal_states] = True
        return reachable(JointModel(f.transitions, f.policy, f.observation, self.world_of, 1).chain(), f.initial, goal)

    def accurate_states(self) -> int:
        """States of the accurate controller from the learner's view: the reachable joint states
        where the learner does not see what the teacher sees; the teacher's own reachable
        controller states where it does (E -> F), since then the history determines them."""
        reach = np.nonzero(self.reachable())[0]
        if self.teacher_states > 1:
            return int(len(np.unique(reach % self.teacher_states)))
        return int(len(reach))


def teacher_joint_model(world: GridWorld, teacher, learner_observation: np.ndarray) -> JointModel:
    """C^L of one teacher: the route teacher sees the exact state (its controller is the world
    state itself, K = 1); an FSC teacher brings its own states."""
    if isinstance(teacher, RouteTeacher):
        return JointModel(list(world.transition_matrices), teacher.policy,
                          np.asarray(learner_observation), np.arange(world.n_states), 1)
    if not isinstance(teacher, FSCTeacher):
        raise TypeError(f"no joint model for a {type(teacher).__name__}")
    return joint_model(world.transition_matrices, teacher.psi, teacher.eta,
                       world.observations[teacher.observation_model], learner_observation)


def segment_models(world: GridWorld, route: Route, tol: float = 1e-12) -> list[SegmentModel]:
    """The floor filter of every segment, in route order."""
    out = []
    x, y = route.segments[0][2][0]
    start = np.zeros(world.n_states)
    start[world.state_index(x, y, route.start_heading)] = 1.0
    for (name, teacher, learner_obs, cap), (_, _, cells) in zip(segment_teachers(world, route), route.segments):
        joint = teacher_joint_model(world, teacher, learner_obs)
        if joint.teacher_states == 1:
            initial = joint.initial(start)
        else:
            initial = joint.initial(start, teacher.initial, world.observations[teacher.observation_model])
        goal = (joint.world_of // N_HEADINGS) == world.cell_index[cells[-1]]
        filt = LearnerViewFilter(pathfinding_observations(), list(ACTION_NAMES), joint.eta_l, joint.psi_l,
                                 joint.observation, initial)
        out.append(SegmentModel(name, filt, np.nonzero(goal)[0], joint.world_of, joint.teacher_states))
        if len(out) < len(route.segments):  # where the next segment starts (none after the last)
            arrived = arrival(joint.chain(), initial, goal, cap, tol)
            start = np.bincount(joint.world_of, weights=arrived, minlength=world.n_states)
            start /= start.sum()
    return out


def route_floor(models: list[SegmentModel]) -> LearnerViewFilter:
    """The floor of one model of the whole route (learned on every segment's episodes, not told
    which segment an episode is): the segments' filters as one mixture, each segment as likely at
    a reset (the protocol traverses each once per repetition). Where a segment's first
    observations look like another's start, it predicts worse than that segment's own filter,
    whatever the learner (docs/ppr.md, "Known limits")."""
    return mixture_filter([m.filter for m in models], np.full(len(models), 1.0 / len(models)))


def visited_states(states, n_states: int) -> np.ndarray:
    """(n_states,) bool: the world states at which a rollout's teacher acted (each episode's
    states but its last, the one after the last action)."""
    seen = np.zeros(n_states, dtype=bool)
    for st in states:
        seen[np.asarray(st, dtype=np.int64)[:-1]] = True
    return seen


class _DataWorldFilter(LearnerViewFilter):
    """:class:`LearnerViewFilter` that knows the world's transitions only from the states in
    ``known`` (bool per joint state): the belief mass on the other states goes anywhere, uniformly
    over all joint states, at the next step."""

    def __init__(self, *args, known: np.ndarray):
        super().__init__(*args)
        self.known = np.asarray(known, dtype=bool)

    def _advance(self, b: np.ndarray, action: int) -> np.ndarray:
        lost = float(b[~self.known].sum())
        return super()._advance(np.where(self.known, b, 0.0), action) + lost / len(b)


def floor_on_support(filt: LearnerViewFilter, world_of: np.ndarray, support: np.ndarray,
                     world: bool = False) -> LearnerViewFilter:
    """The floor told only what training data show: C^L with Psi^L kept on the joint states whose
    world state is in ``support`` (bool per world state, e.g. :func:`visited_states` of the
    training rollout) and uniform elsewhere, as the route teacher's row is off its route; with
    ``world`` also the world's transitions known only from those states (from any other state the
    chair may go anywhere: the belief mass there is spread uniformly). With ``world`` false the
    world model stays exact. Neither is a learner (both know the data's part exactly): they measure
    what the floor's advantage owes to knowledge the data do not hold (docs/driving.md)."""
    known = np.asarray(support, dtype=bool)[np.asarray(world_of, dtype=np.int64)]
    policy = np.where(known[:, None], filt.policy, 1.0 / filt.n_actions)
    args = (filt.observations, filt.actions, filt.transitions, policy, filt.observation, filt.initial)
    return _DataWorldFilter(*args, known=known) if world else LearnerViewFilter(*args)


@dataclass
class SensorFloor:
    """C^L of the obstacle task under a calibrated sensor: the floor of any learner of the noisy
    stream (:func:`sim.rollout.sensed_stream`).

    The chair keeps its reading while it stands still and refuses a forward its reading blocks,
    so the reading is part of the hidden state: joint states ``h = s * |O| + o`` (world state s,
    current reading o), whose learner observation is ``o`` itself. After action a the chair
    stands still with probability ``1 - p`` (a fault) or when a = forward and o blocks it
    (a refusal), keeping (s, o); otherwise it moves to s' = next(s, a) and reads o' ~ Pr(o' | s').
    The teacher's Psi^L is its policy at the true observation of s.
    """

    filter: LearnerViewFilter
    chain: sparse.csr_matrix
    start: np.ndarray  # the joint distribution at a stream's first step

    def predictions(self, episodes) -> np.ndarray:
        return stream_predictions(self.filter, self.chain, self.start, episodes)

    def reactive_limit(self, steps: int = 100) -> np.ndarray:
        """(|O|, |A|): the best predictor that sees only the current reading, E[Psi | o^L] under
        the joint distribution averaged over the first ``steps`` steps of a stream (what
        counting actions per reading converges to on such streams). Its RMSD above the floor
        is what the history is worth to a learner."""
        mass, total = self.start.copy(), np.zeros_like(self.start)
        chain_t = self.chain.T.tocsr()
        for _ in range(steps):
            total += mass
            mass = chain_t @ mass
        obs = self.filter.observation
        table = np.full((self.filter.n_observations, self.filter.n_actions), 1.0 / self.filter.n_actions)
        for o in range(self.filter.n_observations):
            w = total * (obs == o)
            if w.sum() > 0:
                table[o] = w @ self.filter.policy / w.sum()
        return table

    def evaluate(self, episodes, distributions) -> dict:
        """RMSD and KL of the floor along consecutive episodes of one stream (as
        :func:`learning.metrics.evaluate` scores a model)."""
        predicted = self.predictions(episodes)
        true = np.concatenate([d for d, e in zip(distributions, episodes) if len(e)])
        return {"rmsd": rmsd_of(predicted, true), "kl": kl_of(predicted, true), "steps": int(len(true))}


def sensor_floor(world: GridWorld, sensor, abnormal: bool = False) -> SensorFloor:
    """The learner-view floor of the obstacle task with the learner reading through ``sensor``
    (a :class:`~sim.sensor_model.SensorModel` or its file) and the teacher seeing the truth."""
    from sim.sensor_model import load_sensor, sensed_ahead

    sensor = load_sensor(sensor, world)
    reading = sensor.distribution("obstacle")  # (S, O)
    n, n_obs = reading.shape
    blocks = sensed_ahead("obstacle", n)
    p = world.success_prob
    teacher = obstacle_teacher(world, abnormal)
    h = np.arange(n * n_obs)
    s_of, o_of = h // n_obs, h % n_obs
    transitions = []
    for a in range(world.n_actions):
        refused = blocks[s_of, o_of] if a == Action.FORWARD else np.zeros(len(h), dtype=bool)
        move = np.where(refused, 0.0, p)
        rows, cols, vals = [h], [h], [1.0 - move]
        s_next = world.next_state[s_of, a]
        for o2 in range(n_obs):
            pr = move * reading[s_next, o2]
            keep = pr > 0
            rows.append(h[keep])
            cols.append(s_next[keep] * n_obs + o2)
            vals.append(pr[keep])
        transitions.append(sparse.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                                             shape=(len(h), len(h))))
    psi_l = teacher.psi[world.observations["obstacle"][s_of]]
    start = (reading / n).ravel()  # a uniformly random free state, read once
    filt = LearnerViewFilter(observation_names("obstacle"), list(ACTION_NAMES), transitions, psi_l, o_of, start)
    chain = JointModel(transitions, psi_l, o_of, s_of, 1).chain()
    return SensorFloor(filt, chain, start)

