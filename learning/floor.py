"""The learner-view controller C^L of the paper's section 5.3: the floor of every learner.

The teacher is a finite-state controller (Psi, eta) that acts on its own observations O^T; the
learner sees other observations O^L of the same world. World and teacher together are a hidden
Markov process over joint states ``j = s * K + z`` (world state s, teacher state z). Given the
world's transitions, the teacher's controller and what each side observes, the Bayes filter over
joint states (:class:`LearnerViewFilter`) gives the best prediction any learner can make from its
own observations and the teacher's actions: C^L with node set the joint states, Psi^L the
teacher's action distribution per joint state and eta^L the joint transition after an action.

Everything here takes plain arrays (this package never sees a world): :func:`joint_model` builds
C^L from the world's transition matrices and the teacher's controller; ``sim.floor`` supplies those
arrays for the route segments of the pathfinding task.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import sparse

from learning.policy import PolicyModel


@dataclass
class JointModel:
    """C^L in arrays: ``eta_l[a]`` the (J, J) joint transitions after action a, ``psi_l`` (J, |A|)
    the teacher's action distribution per joint state, ``observation`` (J,) the learner's
    observation id per joint state, ``world_of`` (J,) the world state of each joint state, and
    ``teacher_states`` K."""

    eta_l: list
    psi_l: np.ndarray
    observation: np.ndarray
    world_of: np.ndarray
    teacher_states: int

    def initial(self, world_start: np.ndarray, teacher_initial=None, teacher_observation=None) -> np.ndarray:
        """The joint distribution at a reset: the world state from ``world_start``; the teacher's
        first state from ``teacher_initial[o^T_1]`` (z_1 ~ initial[o_1]) when it has memory."""
        if self.teacher_states == 1:
            return np.asarray(world_start, dtype=float).copy()
        first = np.asarray(teacher_initial, dtype=float)[np.asarray(teacher_observation)]
        return (np.asarray(world_start, dtype=float)[:, None] * first).ravel()

    def chain(self) -> sparse.csr_matrix:
        """The joint Markov chain under the teacher's policy: sum_a diag(Psi^L[:, a]) eta^L[a]."""
        return sum(sparse.diags(self.psi_l[:, a]) @ sparse.csr_matrix(self.eta_l[a])
                   for a in range(len(self.eta_l))).tocsr()


def joint_model(transitions, psi, eta, teacher_observation, learner_observation) -> JointModel:
    """C^L from the world's transitions and the teacher's controller.

    Parameters
    ----------
    transitions : sequence of (S, S) sparse matrices
        Pr(s' | s, a) of the world, one per action.
    psi : (K, |A|) array
        The teacher's Psi: Pr(a | z).
    eta : (K, |A|, |O^T|, K) array
        The teacher's eta: Pr(z' | z, a, o'), o' its observation of the next world state.
    teacher_observation : (S,) int array
        The teacher's observation id of each world state (O^T).
    learner_observation : (S,) int array
        The learner's observation id of each world state (O^L).

    Returns
    -------
    JointModel
        with joint index ``j = s * K + z``.
    """
    psi, eta = np.asarray(psi, dtype=float), np.asarray(eta, dtype=float)
    teacher_observation = np.asarray(teacher_observation, dtype=np.int64)
    n, k = transitions[0].shape[0], psi.shape[0]
    s_idx, z_idx = np.repeat(np.arange(n), k), np.tile(np.arange(k), n)
    eta_l = []
    for a in range(len(transitions)):
        t = sparse.coo_matrix(transitions[a])
        # Pr(j' | j, a) = Pr(s' | s, a) eta[z, a, o^T(s'), z']: one (K, K) block per world transition
        blocks = eta[:, a][:, teacher_observation[t.col], :].transpose(1, 0, 2)  # (nnz, K, K)
        nz, z, z2 = np.nonzero(blocks)
        eta_l.append(sparse.csr_matrix(
            (t.data[nz] * blocks[nz, z, z2], (t.row[nz] * k + z, t.col[nz] * k + z2)), shape=(n * k, n * k)))
    return JointModel(eta_l, psi[z_idx], np.asarray(learner_observation, dtype=np.int64)[s_idx], s_idx, k)


def reachable(chain: sparse.csr_matrix, initial: np.ndarray, absorbing: np.ndarray) -> np.ndarray:
    """States reachable from ``initial``'s support before an absorbing state ends the run."""
    reach = initial > 0
    while True:
        grown = reach | (chain.T @ (reach & ~absorbing).astype(float) > 0)
        if np.array_equal(grown, reach):
            return reach & ~absorbing
        reach = grown


def arrival(chain: sparse.csr_matrix, initial: np.ndarray, absorbing: np.ndarray, cap: int,
            tol: float = 1e-12) -> np.ndarray:
    """The distribution over absorbing states at absorption within ``cap`` steps (the mass that has
    not arrived by then is counted where it is, which is in the absorbing set for no run here)."""
    mass = np.asarray(initial, dtype=float).copy()
    arrived = np.zeros_like(mass)
    for _ in range(cap):
        arrived += np.where(absorbing, mass, 0.0)
        mass = np.where(absorbing, 0.0, mass)
        if mass.sum() < tol:
            break
        mass = chain.T @ mass
    return arrived + np.where(absorbing, mass, 0.0)


class LearnerViewFilter(PolicyModel):
    """The Bayes filter over C^L's joint states, as a :class:`PolicyModel` (so the same metrics
    apply). ``transitions[a]`` (J, J) is eta^L, ``policy`` (J, |A|) Psi^L, ``initial`` (J,) the
    distribution at a reset, and ``observation`` what the learner sees of a joint state: its id
    (J,) when the learner's observation is a function of the state, or the matrix (J, |O^L|) of
    Pr(o^L | j) when it is drawn afresh at every step (a noisy sensor)."""

    def __init__(self, observations: list[str], actions: list[str], transitions, policy, observation, initial):
        self.observations = list(observations)
        self.actions = list(actions)
        self.transitions = list(transitions)
        self.policy = np.asarray(policy, dtype=float)
        observation = np.asarray(observation)
        if observation.ndim == 1:
            self.observation = observation.astype(np.int64)
        elif observation.ndim == 2 and observation.shape == (len(self.policy), len(self.observations)):
            self.observation = observation.astype(float)
        else:
            raise ValueError(f"observation must be (J,) ids or a (J, |O^L|) = ({len(self.policy)}, "
                             f"{len(self.observations)}) matrix of Pr(o | j), got shape {observation.shape}")
        self.initial = np.asarray(initial, dtype=float)
        self._transposed = [t.T for t in self.transitions]  # b' = T^T b, as a sparse product
        self.reset()

    @property
    def stochastic(self) -> bool:
        """The learner's observation is a distribution per joint state."""
        return self.observation.ndim == 2

    def _likelihood(self, observation: int) -> np.ndarray:
        """Pr(o^L = observation | j) for every joint state."""
        if self.stochastic:
            return self.observation[:, observation]
        return (self.observation == observation).astype(float)

    def reset(self) -> None:
        self.belief = self.initial.copy()

    def _conditioned(self, observation: int) -> np.ndarray:
        likelihood = self._likelihood(observation)
        b = self.belief * likelihood
        total = b.sum()
        # an observation the model deems impossible: fall back on the states that show it
        if total <= 0:
            b = likelihood
            total = b.sum()
            if total <= 0:
                return self.belief
        return b / total

    def predict(self, observation: int) -> np.ndarray:
        p = self._conditioned(observation) @ self.policy
        s = p.sum()
        return p / s if s > 0 else np.full(self.n_actions, 1.0 / self.n_actions)

    def update(self, observation: int, action: int) -> None:
        b = self._conditioned(observation) * self.policy[:, action]
        total = b.sum()
        b = b / total if total > 0 else self._conditioned(observation)
        self.belief = self._advance(b, action)

    def _advance(self, b: np.ndarray, action: int) -> np.ndarray:
        """The belief after the world's move under ``action``: b' = T_a^T b."""
        return np.asarray(self._transposed[action] @ b).ravel()

    def to_json(self) -> dict:
        """The floor has no file format: it is rebuilt from the world's exact model each time."""
        raise TypeError("the learner-view floor is not saved; rebuild it with sim.floor.segment_models")


def mixture_filter(filters, weights) -> LearnerViewFilter:
    """The Bayes filter of a process that draws one of ``filters``' hidden processes at each reset
    (the k-th with probability ``weights[k]``) and then runs it: their joint states side by side
    (block-diagonal transitions), the reset distribution their initial ones weighted.

    It is the floor of *one* model learned on episodes of several tasks that the learner is not
    told apart (the whole pathfinding route in one model): it knows which task an episode is only
    as far as the learner's own history shows it, which the per-task filters are told.

    Parameters
    ----------
    filters : sequence of LearnerViewFilter
        Over the same observations and actions, each with its own joint states.
    weights : sequence of float
        The probability of each at a reset (non-negative, summing to 1).
    """
    filters = list(filters)
    weights = np.asarray(weights, dtype=float)
    if not filters or len(weights) != len(filters) or np.any(weights < 0) or not np.isclose(weights.sum(), 1.0):
        raise ValueError(f"one non-negative weight per filter summing to 1, got {weights.tolist()} for {len(filters)}")
    first = filters[0]
    if any(f.observations != first.observations or f.actions != first.actions for f in filters):
        raise ValueError("the filters must share their observations and actions")
    if len({f.stochastic for f in filters}) != 1:
        raise ValueError("the filters must all have observation ids or all observation matrices")
    transitions = [sparse.block_diag([sparse.csr_matrix(f.transitions[a]) for f in filters]).tocsr()
                   for a in range(len(first.actions))]
    stack = np.vstack if first.stochastic else np.concatenate
    return LearnerViewFilter(first.observations, first.actions, transitions,
                             np.concatenate([f.policy for f in filters]), stack([f.observation for f in filters]),
                             np.concatenate([w * f.initial for w, f in zip(weights, filters)]))


def stream_predictions(filt: LearnerViewFilter, chain: sparse.csr_matrix, start: np.ndarray, episodes) -> np.ndarray:
    """The floor's predictions ``(L, |A|)`` along consecutive episodes cut from one stream: each
    episode starts from the joint distribution the stream has reached there, ``start`` advanced
    by ``chain`` (the joint chain, :meth:`JointModel.chain`) one step per step before it."""
    mass = np.asarray(start, dtype=float).copy()
    chain_t = sparse.csr_matrix(chain).T.tocsr()
    parts = []
    initial = filt.initial
    try:
        for episode in episodes:
            episode = np.asarray(episode, dtype=np.int64).reshape(-1, 2)
            filt.initial = mass / mass.sum()
            parts.append(filt.predict_episode(episode))
            for _ in range(len(episode)):
                mass = chain_t @ mass
    finally:
        filt.initial = initial
    return np.concatenate(parts) if parts else np.zeros((0, filt.n_actions))

