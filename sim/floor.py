"""The pathfinding floor: the learner-view controller C^L (paper section 5.3) of each route segment.

``sim`` supplies the arrays (the world's transitions, each segment's teacher, what the learner
sees) and :mod:`learning.floor` builds C^L and its filter from them. A segment's reset
distribution is exact: A with the route's start heading; each later segment starts where the last
one arrived, computed by absorbing the previous segment's chain in its goal cell.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from learning.floor import JointModel, LearnerViewFilter, arrival, joint_model, reachable
from sim.core import ACTION_NAMES, N_HEADINGS
from sim.maps import Route
from sim.rollout import pathfinding_observations, segment_teachers
from sim.teachers import FSCTeacher, RouteTeacher
from sim.world import GridWorld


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
        arrived = arrival(joint.chain(), initial, goal, cap, tol)
        start = np.bincount(joint.world_of, weights=arrived, minlength=world.n_states)
        start /= start.sum()
    return out
