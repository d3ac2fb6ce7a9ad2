"""Baum-Welch (EM) for a finite-state controller: the paper's baseline (sections 5.1 and 6.2).

The controller is an input-output HMM: the observations drive its transitions and the actions are
what it emits (docs/spec.md section 4): s_1 ~ initial[o_1], a_i ~ psi[s_i], s_{i+1} ~ eta[s_i, a_i,
o_{i+1}]. Observations are inputs, so the likelihood maximised is Pr(a_1..a_n | o_1..o_n) summed
over the episodes, each starting at a reset point.

One EM loop (:meth:`BaumWelch._em`), one forward-backward (:mod:`learning.forward_backward`), one
convergence monitor (:class:`ConvergenceMonitor`), in the manner of hmmlearn's ``base.py``:

- E-step: a scaled forward-backward pass, vectorised across all the episodes of (about) the same
  length (time-major arrays of shape (L, E, K), shorter episodes padded with identity steps), the
  Python loop running over the L steps only, the forward and backward passes in the same loop.
  Identical episodes are merged first and weighted by their count (exact; 3-step episodes over 3
  observations and 3 actions have at most 729 distinct values, however many there are).
- M-step: expected counts of (o_1, s_1), (s_i, a_i) and (s_i, a_i, o_{i+1}, s_{i+1}), plus
  ``smoothing`` (add-alpha, i.e. a symmetric Dirichlet prior of 1 + alpha, the MAP estimate),
  normalised; a row with no mass at all becomes uniform.
- Convergence: the per-step log-likelihood gain of an iteration below ``tol``, or ``max_iter``
  iterations. ``history_`` holds the log-likelihood computed in each iteration's E-step, i.e.
  before that iteration's M-step, as hmmlearn's ``monitor_.history`` does.
- Restarts: ``n_restarts`` random starts (rows drawn uniformly from the simplex, one
  ``numpy.random.Generator`` seeded with ``seed``), keeping the best training log-likelihood.
  The runs are stepped together, each with its own monitor (``_e_steps`` takes the list of
  runs: one at a time for the FSC, side by side in one pass for the mode controller).

:class:`ModeControllerEM` is the same EM for a controller of a few hidden modes that acts on the
current observation, written as an FSC of modes x observations states with its M-step tied to
that form (the learner's EM candidate, docs/ppr.md "The mode controller").

``tied_transitions=True`` is a test mode: eta[s, a, o', s'] does not depend on the action a, so
with a single observation symbol the controller is a plain HMM over actions (hmmlearn's
``CategoricalHMM`` with startprob = initial[0], transmat = eta[:, a, 0, :], emissionprob = psi).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from learning.episodes import EpisodeSet, check_episode_set
from learning.errors import UserInputError
from learning.forward_backward import (
    Group,
    ModeStats,
    Stats,
    forward_backward,
    mode_forward_backward_runs,
    prepare_groups,
)
from learning.fsc import FSCModel, validate_parameters
from learning.probability import normalise_rows


class ConvergenceMonitor:
    """Iteration cap and tolerance on the per-step log-likelihood gain, with the history kept.

    ``report(log_likelihood)`` is called once per iteration with the E-step log-likelihood;
    ``converged`` is true once ``max_iter`` reports were made or the last gain per step is below
    ``tol`` (a decrease counts as converged, as in hmmlearn).
    """

    def __init__(self, tol: float, max_iter: int, n_steps: int) -> None:
        self.tol = tol
        self.max_iter = max_iter
        self.n_steps = n_steps
        self.history: list[float] = []

    def report(self, log_likelihood: float) -> None:
        self.history.append(float(log_likelihood))

    @property
    def iter(self) -> int:
        return len(self.history)

    @property
    def gain_converged(self) -> bool:
        h = self.history
        return len(h) >= 2 and (h[-1] - h[-2]) / self.n_steps < self.tol

    @property
    def converged(self) -> bool:
        return self.iter >= self.max_iter or self.gain_converged


@dataclass
class RestartResult:
    """One EM run: where it started, where it ended, how it got there."""

    log_likelihood: float
    n_iter: int
    converged: bool
    history: list[float]
    initial: np.ndarray
    psi: np.ndarray
    eta: np.ndarray


class BaumWelch:
    """Learn a K-state FSC from episodes by EM, in the scikit-learn manner: ``fit(data) -> self``.

    Parameters
    ----------
    n_states : number of controller states K.
    n_restarts : random starts; the one with the best training log-likelihood is kept.
    max_iter : iteration cap per start.
    tol : stop when one iteration gains less than ``tol`` in log-likelihood per step.
    smoothing : add-alpha pseudo-count added to every expected count in the M-step (0: maximum
        likelihood; alpha: MAP under a symmetric Dirichlet(1 + alpha) prior).
    seed : seed of the ``numpy.random.Generator`` that draws the random starts.
    tied_transitions : test mode; transitions do not depend on the action.
    init : ``None`` (random starts) or an explicit start, an :class:`FSCModel` or a tuple
        ``(initial, psi, eta)``; then a single run starts from it and ``n_restarts`` is ignored.
    merge_duplicates : merge identical episodes before EM (exact; off only to measure its effect).
    extra_inits : explicit starts (as ``init``) run besides the random ones, after them; the
        best of all the runs is kept (a tie goes to the earlier).

    Attributes set by :meth:`fit`: ``model_`` (:class:`FSCModel`), ``log_likelihood_`` (of
    ``model_`` on the training data), ``history_`` (E-step log-likelihood of each iteration of the
    kept run), ``n_iter_``, ``converged_`` (the tolerance was reached before the cap),
    ``restarts_`` (a :class:`RestartResult` per start), ``best_restart_``, ``n_steps_``.
    """

    def __init__(
        self,
        n_states: int = 3,
        n_restarts: int = 10,
        max_iter: int = 1000,
        tol: float = 1e-7,
        smoothing: float = 1.0,
        seed: int | None = None,
        tied_transitions: bool = False,
        init=None,
        merge_duplicates: bool = True,
        extra_inits=(),
    ) -> None:
        self.n_states = n_states
        self.n_restarts = n_restarts
        self.max_iter = max_iter
        self.tol = tol
        self.smoothing = smoothing
        self.seed = seed
        self.tied_transitions = tied_transitions
        self.init = init
        self.merge_duplicates = merge_duplicates
        self.extra_inits = extra_inits

    # ------------------------------------------------------------------ checks
    def _check_size(self) -> None:
        if not isinstance(self.n_states, (int, np.integer)) or self.n_states < 1:
            raise UserInputError(f"the number of states must be a positive integer, got {self.n_states!r}")

    def _check(self) -> None:
        self._check_size()
        if not isinstance(self.n_restarts, (int, np.integer)) or self.n_restarts < 1:
            raise UserInputError(f"the number of restarts must be at least 1, got {self.n_restarts!r}")
        if not isinstance(self.max_iter, (int, np.integer)) or self.max_iter < 1:
            raise UserInputError(f"the iteration cap must be at least 1, got {self.max_iter!r}")
        if not (self.smoothing >= 0 and np.isfinite(self.smoothing)):
            raise UserInputError(f"the smoothing must be a finite number >= 0, got {self.smoothing!r}")
        if np.isnan(self.tol):
            raise UserInputError("the tolerance must be a number, got nan")

    # -------------------------------------------------------------- parameters
    def _controller_states(self, n_obs: int) -> int:
        """The FSC's number of states on data of ``n_obs`` observations."""
        return self.n_states

    def _random_start(self, rng: np.random.Generator, n_obs: int, n_act: int):
        k = self.n_states
        initial = rng.dirichlet(np.ones(k), size=n_obs)
        psi = rng.dirichlet(np.ones(n_act), size=k)
        if self.tied_transitions:
            trans = rng.dirichlet(np.ones(k), size=(k, n_obs))  # (K, O, K)
            eta = np.repeat(trans[:, None], n_act, axis=1)
        else:
            eta = rng.dirichlet(np.ones(k), size=(k, n_act, n_obs))
        return initial, psi, eta

    def _explicit_start(self, n_obs: int, n_act: int, init=None):
        init = self.init if init is None else init
        if isinstance(init, FSCModel):
            init = (init.initial, init.psi, init.eta)
        initial, psi, eta = validate_parameters("<init>", n_obs, n_act, *init)
        if psi.shape[0] != self._controller_states(n_obs):
            raise UserInputError(
                f"<init>: the start has {psi.shape[0]} states, the learner {self._controller_states(n_obs)}"
            )
        return initial.copy(), psi.copy(), eta.copy()

    def _m_step(self, s: Stats):
        alpha = float(self.smoothing)
        initial = normalise_rows(s.initial + alpha)
        psi = normalise_rows(s.psi + alpha)
        if self.tied_transitions:
            trans = normalise_rows(s.eta.sum(axis=1) + alpha)  # (K, O, K)
            eta = np.repeat(trans[:, None], s.eta.shape[1], axis=1)
        else:
            eta = normalise_rows(s.eta + alpha)
        return initial, psi, eta

    def _groups(self, data: EpisodeSet, runs: int) -> list[Group]:
        return prepare_groups(data, self.merge_duplicates, self._controller_states(data.n_observations))

    def _e_steps(self, params: list, groups: list[Group], stats: bool = True) -> list:
        """The E-step of each of the runs ``params`` (one at a time here; together where the model
        has a batched pass, :class:`ModeControllerEM`)."""
        return [forward_backward(*p, groups, stats=stats) for p in params]

    def _as_fsc(self, params):
        """(initial, psi, eta) of the parameters EM works on."""
        return params

    # ------------------------------------------------------------------- EM
    def _em(self, starts: list, groups: list[Group], n_steps: int) -> list[RestartResult]:
        """EM from each of ``starts``, the runs stepped together (each its own monitor; a run
        leaves the batch once it has converged, so each follows the path it would alone, to
        rounding: a batch's passes are rescaled at every step for all its runs where one run's
        probabilities get tiny, see :func:`learning.forward_backward._passes`)."""
        params = list(starts)
        monitors = [ConvergenceMonitor(self.tol, self.max_iter, n_steps) for _ in starts]
        active = list(range(len(starts)))
        while active:
            for i, stats in zip(active, self._e_steps([params[i] for i in active], groups)):
                monitors[i].report(stats.log_likelihood)
                params[i] = self._m_step(stats)
            active = [i for i in active if not monitors[i].converged]
        finals = self._e_steps(params, groups, stats=False)
        results = []
        for p, monitor, final in zip(params, monitors, finals):
            initial, psi, eta = self._as_fsc(p)
            results.append(RestartResult(
                log_likelihood=final.log_likelihood,
                n_iter=monitor.iter,
                converged=monitor.gain_converged,
                history=monitor.history,
                initial=initial,
                psi=psi,
                eta=eta,
            ))
        return results

    def fit(self, data: EpisodeSet) -> BaumWelch:
        check_episode_set(data)
        self._check()
        n_obs, n_act = data.n_observations, data.n_actions
        n_steps = data.n_steps
        if self.init is not None:
            starts = [self._explicit_start(n_obs, n_act)]
        else:
            rng = np.random.default_rng(self.seed)
            starts = [self._random_start(rng, n_obs, n_act) for _ in range(self.n_restarts)]
            starts += [self._explicit_start(n_obs, n_act, init) for init in self.extra_inits]
        self.restarts_ = self._em(starts, self._groups(data, len(starts)), n_steps)
        scores = [r.log_likelihood if np.isfinite(r.log_likelihood) else -np.inf for r in self.restarts_]
        self.best_restart_ = int(np.argmax(scores))
        best = self.restarts_[self.best_restart_]
        self.model_ = FSCModel(data.observations, data.actions, best.initial, best.psi, best.eta)
        self.log_likelihood_ = best.log_likelihood
        self.history_ = list(best.history)
        self.n_iter_ = best.n_iter
        self.converged_ = best.converged
        self.n_steps_ = n_steps
        return self

    def score(self, data: EpisodeSet) -> float:
        """Log-likelihood of ``data`` (actions given observations) under ``model_``."""
        m = self.model_
        groups = prepare_groups(data, True, m.n_states)
        return forward_backward(m.initial, m.psi, m.eta, groups, stats=False).log_likelihood


def e_step_log_likelihood(model: FSCModel, data: EpisodeSet) -> float:
    """The forward pass's log-likelihood of ``data`` under ``model`` (the E-step's number)."""
    groups = prepare_groups(data, False, model.n_states)
    return forward_backward(model.initial, model.psi, model.eta, groups, stats=False).log_likelihood


class ModeControllerEM(BaumWelch):
    """Learn a controller with hidden modes that acts on what it perceives, by EM: ``fit(data)
    -> self``.

    In mode s, perceiving o, it acts a ~ pi[s, o] and moves to mode s' ~ T[s, o, a]; the first
    mode is drawn from b0, before the first observation. This is the form of a teacher whose
    memory is a few modes (flipped by its actions, by what it perceives, or at random), and it
    has far fewer free parameters than a free FSC of as many states: |O| K (|A| - 1) + |O| |A| K (K - 1) +
    K - 1 against K |O| states' K |O| (|A| - 1) + K |O|^2 |A| (K |O| - 1) + |O| (K |O| - 1).
    It is written as an :class:`FSCModel` of K |O| states, state (s, o) at index s |O| + o,
    which acts with pi[s, o] and moves to (s', o') with probability T[s, o, a, s'], o' being the
    next observation (:meth:`layout`). EM works on (b0, pi, T) themselves: the E-step is the
    forward-backward over the K modes (:func:`learning.forward_backward.mode_forward_backward`,
    the same passes as the baseline's, equal to them on the laid-out FSC in K^2 rather than
    (K |O|)^2 work a step), the EM loop, convergence and restarts are :class:`BaumWelch`'s, and the
    M-step normalises the expected counts of the first mode, of (s, o) -> a and of (s, o, a) -> s'.

    Parameters
    ----------
    n_modes : number of modes K.
    n_restarts, max_iter, tol, smoothing, seed, init, merge_duplicates, extra_inits : as for
        :class:`BaumWelch`; ``smoothing`` is added to the counts of pi, of T and of b0.

    Attributes set by :meth:`fit`: those of :class:`BaumWelch`; ``model_`` has ``n_modes`` x
    (observations) states.
    """

    def __init__(
        self,
        n_modes: int = 2,
        n_restarts: int = 10,
        max_iter: int = 1000,
        tol: float = 1e-7,
        smoothing: float = 1.0,
        seed: int | None = None,
        init=None,
        merge_duplicates: bool = True,
        extra_inits=(),
    ) -> None:
        self.n_modes = n_modes
        self.n_restarts = n_restarts
        self.max_iter = max_iter
        self.tol = tol
        self.smoothing = smoothing
        self.seed = seed
        self.init = init
        self.merge_duplicates = merge_duplicates
        self.extra_inits = extra_inits

    def _check_size(self) -> None:
        if not isinstance(self.n_modes, (int, np.integer)) or self.n_modes < 1:
            raise UserInputError(f"the number of modes must be a positive integer, got {self.n_modes!r}")

    def _controller_states(self, n_obs: int) -> int:
        return self.n_modes * n_obs

    def _groups(self, data: EpisodeSet, runs: int) -> list[Group]:
        return prepare_groups(data, self.merge_duplicates, self.n_modes, modes=True, runs=runs)

    def _e_steps(self, params: list, groups: list[Group], stats: bool = True) -> list[ModeStats]:
        return mode_forward_backward_runs(params, groups, stats=stats)

    def _as_fsc(self, params):
        b0, pi, T = params
        return self.layout(b0, pi.reshape(-1, pi.shape[2]), T)

    def _random_start(self, rng: np.random.Generator, n_obs: int, n_act: int):
        k = self.n_modes
        b0 = rng.dirichlet(np.ones(k))
        pi = rng.dirichlet(np.ones(n_act), size=k * n_obs)  # (K O, A)
        T = rng.dirichlet(np.ones(k), size=(k, n_obs, n_act))  # (K, O, A, K)
        return b0, pi.reshape(k, n_obs, n_act), T

    def _explicit_start(self, n_obs: int, n_act: int, init=None):
        """The start ``init`` (an FSC of the :meth:`layout`) as (b0, pi, T); a
        :class:`UserInputError` where it is not of that form."""
        initial, psi, eta = super()._explicit_start(n_obs, n_act, init)
        b0, pi, T = self.unlayout(initial, psi, eta, self.n_modes)
        laid_initial, _, laid_eta = self.layout(b0, psi, T)
        if not (np.allclose(laid_initial, initial) and np.allclose(laid_eta, eta)):
            raise UserInputError("<init>: the start is not a mode controller laid out as an FSC "
                                 "(ModeControllerEM.layout)")
        return b0, pi, T

    @staticmethod
    def unlayout(initial: np.ndarray, psi: np.ndarray, eta: np.ndarray, n_modes: int):
        """(b0, pi, T) of an FSC that :meth:`layout` wrote, pi as (K, |O|, |A|): the inverse of
        :meth:`layout` (read where the layout puts them; other entries are not looked at)."""
        n_obs, n_act = initial.shape[0], psi.shape[1]
        b0 = initial[0, 0::n_obs].copy()
        T = eta[:, :, 0, 0::n_obs].reshape(n_modes, n_obs, n_act, n_modes).copy()
        return b0, psi.reshape(n_modes, n_obs, n_act).copy(), T

    def fit(self, data: EpisodeSet) -> ModeControllerEM:
        """:meth:`BaumWelch.fit`; ``modes_`` is then (b0, pi, T) of ``model_``, pi as (K, |O|, |A|)."""
        super().fit(data)
        m = self.model_
        self.modes_ = self.unlayout(m.initial, m.psi, m.eta, self.n_modes)
        return self

    @staticmethod
    def layout(b0: np.ndarray, pi: np.ndarray, T: np.ndarray):
        """(initial, psi, eta) of the FSC of modes x observations states, from the first mode's
        distribution ``b0`` (K), the actions ``pi`` (K |O|, |A|: row s |O| + o) and the moves
        ``T`` (K, |O|, |A|, K): a start for ``init``."""
        k, n_obs, n_act, _ = T.shape
        initial = np.zeros((n_obs, k * n_obs))
        for o in range(n_obs):
            initial[o, o::n_obs] = b0
        eta = np.zeros((k * n_obs, n_act, n_obs, k * n_obs))
        moves = T.reshape(k * n_obs, n_act, k)
        for o2 in range(n_obs):
            eta[:, :, o2, o2::n_obs] = moves
        return initial, pi, eta

    def _m_step(self, s: ModeStats):
        alpha = float(self.smoothing)
        return normalise_rows(s.b0 + alpha), normalise_rows(s.pi + alpha), normalise_rows(s.T + alpha)
