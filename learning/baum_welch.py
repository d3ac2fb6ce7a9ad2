"""Baum-Welch (EM) for a finite-state controller: the paper's baseline (sections 5.1 and 6.2).

The controller is an input-output HMM: the observations drive its transitions and the actions are
what it emits (SPEC.md section 4): s_1 ~ initial[o_1], a_i ~ psi[s_i], s_{i+1} ~ eta[s_i, a_i,
o_{i+1}]. Observations are inputs, so the likelihood maximised is Pr(a_1..a_n | o_1..o_n) summed
over the episodes, each starting at a reset point.

One EM loop (:meth:`BaumWelch._em`), one forward-backward (:func:`_forward_backward`), one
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

``tied_transitions=True`` is a test mode: eta[s, a, o', s'] does not depend on the action a, so
with a single observation symbol the controller is a plain HMM over actions (hmmlearn's
``CategoricalHMM`` with startprob = initial[0], transmat = eta[:, a, 0, :], emissionprob = psi).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import sparse

from learning.episodes import EpisodeSet, check_episode_set
from learning.errors import UserInputError
from learning.fsc import FSCModel, validate_parameters

#: Episodes x steps x K x K floats handled in one block of the E-step (bounds the memory).
_BLOCK_ELEMENTS = 1 << 22


def _normalise(x: np.ndarray) -> np.ndarray:
    """Rows (last axis) divided by their sums; rows with no mass become uniform."""
    s = x.sum(axis=-1, keepdims=True)
    return np.where(s > 0, x / np.where(s > 0, s, 1.0), 1.0 / x.shape[-1])


@dataclass
class _Stats:
    """Expected counts from one E-step."""

    log_likelihood: float
    initial: np.ndarray  # (O, K)
    psi: np.ndarray  # (K, A)
    eta: np.ndarray  # (K, A, O, K)


@dataclass
class _Group:
    """Episodes padded to one length L, time-major: ``obs`` and ``act`` are (L, E), ``weight``
    (E,) is the number of episodes each column stands for.

    A padded step (after an episode's end) has the transition code of the identity matrix, so it
    changes nothing. The sparse matrices sum per-position quantities into counts, with the weights
    in them and 0 at padded positions: ``sum_init`` (|O|, E) by o_1, ``sum_act`` (|A|, L E) by a_i,
    ``sum_code`` (C, (L-1) E) by the triple (a_i, o_{i+1}, a_{i+1}) whose index is ``code``
    (L-1, E), C = |A| |O| |A| being the index of the identity.
    """

    obs: np.ndarray
    act: np.ndarray
    weight: np.ndarray
    code: np.ndarray
    sum_init: sparse.csr_array
    sum_act: sparse.csr_array
    sum_code: sparse.csr_array


def _one_hot_sum(index: np.ndarray, weight: np.ndarray, n_rows: int) -> sparse.csr_array:
    """The (n_rows, index.size) matrix S with S[index[j], j] = weight[j]: S @ X sums rows of X."""
    values = np.broadcast_to(weight, index.shape).ravel()
    index = index.ravel()
    keep = values != 0
    return sparse.csr_array(
        (values[keep], (index[keep], np.flatnonzero(keep))), shape=(n_rows, index.size)
    )


#: Episodes whose lengths are within this factor of a bucket's longest are padded to it and
#: handled together (at most 1/5 of the work is padding; one group instead of one per length).
_BUCKET_RATIO = 1.25


def _buckets(lengths: list[int]) -> list[list[int]]:
    """Distinct lengths grouped from the longest down, each bucket within _BUCKET_RATIO."""
    out: list[list[int]] = []
    for length in sorted(lengths, reverse=True):
        if out and length * _BUCKET_RATIO >= out[-1][0]:
            out[-1].append(length)
        else:
            out.append([length])
    return out


def _prepare(data: EpisodeSet, merge_duplicates: bool, n_states: int) -> list[_Group]:
    n_obs, n_act = data.n_observations, data.n_actions
    n_codes = n_act * n_obs * n_act
    by_length: dict[int, list[np.ndarray]] = {}
    for i, episode in enumerate(data.episodes):
        if len(episode) == 0:
            continue
        if episode[:, 0].min() < 0 or episode[:, 0].max() >= n_obs:
            raise UserInputError(f"episode {i}: observation id out of range 0..{n_obs - 1}")
        if episode[:, 1].min() < 0 or episode[:, 1].max() >= n_act:
            raise UserInputError(f"episode {i}: action id out of range 0..{n_act - 1}")
        by_length.setdefault(len(episode), []).append(episode)
    if not by_length:
        raise UserInputError("no steps to learn from: every episode is empty")
    groups = []
    for bucket in _buckets(list(by_length)):
        length = bucket[0]
        episodes = [e for n in bucket for e in by_length[n]]
        x = np.full((len(episodes), length, 2), -1, dtype=np.int64)  # -1: padding
        for j, e in enumerate(episodes):
            x[j, : len(e)] = e
        if merge_duplicates:
            x, weight = np.unique(x.reshape(len(x), 2 * length), axis=0, return_counts=True)
            x = x.reshape(len(x), length, 2)
            weight = weight.astype(np.float64)
        else:
            weight = np.ones(len(x))
        # Blocks of episodes so that the (L, E, K, K) arrays stay bounded in memory.
        block = max(1, _BLOCK_ELEMENTS // (length * n_states * n_states))
        for start in range(0, len(x), block):
            part = x[start : start + block]
            real = part[:, :, 0].T >= 0  # (L, E)
            obs = np.ascontiguousarray(np.where(real, part[:, :, 0].T, 0))
            act = np.ascontiguousarray(np.where(real, part[:, :, 1].T, 0))
            w = weight[start : start + block]
            code = (act[:-1] * n_obs + obs[1:]) * n_act + act[1:]
            code = np.where(real[1:], code, n_codes)
            groups.append(_Group(
                obs=obs, act=act, weight=w, code=code,
                sum_init=_one_hot_sum(obs[0], w, n_obs),
                sum_act=_one_hot_sum(act, w[None, :] * real, n_act),
                sum_code=_one_hot_sum(np.minimum(code, n_codes - 1), w[None, :] * real[1:], n_codes),
            ))
    return groups


#: The passes normalise every this many steps (and at the last one); see _passes.
_RENORMALISE_EVERY = 8
#: A normalising constant below this sends the group through the step-by-step careful pass.
_SAFE_SCALE = 1e-200


def _passes(w_table: np.ndarray, w_table_t: np.ndarray, g: _Group, first: np.ndarray,
            every: int, backward: bool):
    """Forward and backward passes of one group, run together, one step at a time.

    alpha_1 = ``first`` / c_1 and alpha_{i+1} = alpha_i M_i / c_{i+1}; beta_L = 1 and
    beta_i = M_i beta_{i+1} / d_i. Rows are normalised every ``every`` steps (c = d = 1 elsewhere)
    and at the last one: any positive scale factors keep the passes exact (the products telescope),
    and a normalising constant >= _SAFE_SCALE bounds everything in between (unnormalised sums
    only decrease). The backward pass has its own scale factors d, so it does not wait for the
    forward one: step t computes alpha_{t+1} and beta_{L-t} in one batched product over the
    stacked (2E, K) rows, with the transposed matrices M^T for the beta half.

    Returns alpha (L, E, K), beta (L, E, K) or None, and c (L, E): sum_i log c_i is the
    log-likelihood.
    """
    length, n = g.obs.shape
    k = first.shape[1]
    rows = 2 * n if backward else n
    mats = np.empty((length - 1, rows, k, k))
    np.take(w_table, g.code, axis=0, out=mats[:, :n])
    if backward:  # M_{L-1-t}^T at step t
        np.take(w_table_t, g.code[::-1], axis=0, out=mats[:, n:])
    state = np.empty((length, rows, k))
    scale = np.ones((length, rows))
    ones = np.ones(k)  # row sums as products: much faster than sum(axis=-1) over K = 3
    c = first @ ones
    scale[0, :n] = c
    np.divide(first, np.where(c > 0, c, 1.0)[:, None], out=state[0, :n])
    state[0, n:] = 1.0
    for t in range(1, length):
        np.einsum("ek,ekj->ej", state[t - 1], mats[t - 1], out=state[t])
        if t % every == 0 or t == length - 1:
            c = state[t] @ ones
            scale[t] = c
            state[t] /= np.where(c > 0, c, 1.0)[:, None]
    if not np.all(scale >= _SAFE_SCALE) and every > 1:  # tiny or zero probabilities
        return _passes(w_table, w_table_t, g, first, 1, backward)
    alpha = state[:, :n]
    beta = state[::-1, n:] if backward else None
    return alpha, beta, scale[:, :n]


def _forward_backward(
    initial: np.ndarray, psi: np.ndarray, eta: np.ndarray, groups: list[_Group], stats: bool = True
) -> _Stats:
    """Scaled forward-backward over all the groups; the log-likelihood and the expected counts.

    With M_i(s, s') = eta[s, a_i, o_{i+1}, s'] psi[s', a_{i+1}] (a K x K matrix per step, looked up
    in the table W of the |A| |O| |A| possible ones), alpha_1 = initial[o_1] * psi[:, a_1] and
    alpha_{i+1} = alpha_i M_i, beta_L = 1 and beta_i = M_i beta_{i+1} (see :func:`_passes` for the
    scaling). The counts: gamma_i by o_1 and by a_i; xi_i summed by (a_i, o_{i+1}), which is W times
    the sums of the outer products alpha_i ⊗ beta_{i+1} by (a_i, o_{i+1}, a_{i+1}), summed over
    a_{i+1}. Every sum over positions is one sparse product with the episodes' weights in it.
    """
    k, n_act = psi.shape
    n_obs = initial.shape[0]
    # W[(a, o', a')] = eta[:, a, o', :] * psi[:, a'] as K x K matrices.
    w_table = (
        eta.transpose(1, 2, 0, 3)[:, :, None, :, :] * psi.T[None, None, :, None, :]
    ).reshape(n_act * n_obs * n_act, k, k)
    n_code = np.zeros_like(w_table)
    w_table = np.concatenate([w_table, np.eye(k)[None]])  # the last one for padded steps
    w_table_t = np.ascontiguousarray(w_table.transpose(0, 2, 1))
    n_init = np.zeros((n_obs, k))
    n_psi = np.zeros((n_act, k))
    total = 0.0
    with np.errstate(divide="ignore", invalid="ignore", over="ignore", under="ignore"):
        for g in groups:
            length, n = g.obs.shape
            first = initial[g.obs[0]] * psi.T[g.act[0]]
            alpha, beta, scale = _passes(w_table, w_table_t, g, first, _RENORMALISE_EVERY, stats)
            total += float((np.log(scale) @ g.weight).sum())
            if not stats:
                continue
            # posteriors: gamma_i = alpha_i beta_i / z_i; xi_i = alpha_i(s) M_i(s, s') beta_{i+1}(s')
            # over c_{i+1} z_{i+1}, since sum_s' (alpha_i M_i)(s') beta_{i+1}(s') = c_{i+1} z_{i+1}
            prod = alpha * beta
            z = prod @ np.ones(k)
            z = np.where(z > 0, z, np.inf)  # 0 only where the episode is impossible
            gamma = (prod / z[:, :, None]).reshape(length * n, k)
            n_init += g.sum_init @ gamma[:n]
            n_psi += g.sum_act @ gamma
            if length > 1:
                right = (beta[1:] / (scale[1:] * z[1:])[:, :, None]).reshape(-1, k)
                left = alpha[:-1].reshape(-1, k)
                for s in range(k):  # sum of the outer products alpha_i ⊗ right_i, row s at a time
                    n_code[:, s, :] += g.sum_code @ (left[:, s : s + 1] * right)
    # xi summed by (a, o', a') is W ⊙ (sum of the outer products); summing a' gives the eta counts.
    n_eta = (n_code * w_table[:-1]).reshape(n_act, n_obs, n_act, k, k).sum(axis=2)
    return _Stats(
        log_likelihood=total,
        initial=n_init,
        psi=n_psi.T,
        eta=n_eta.transpose(2, 0, 1, 3),
    )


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

    # ------------------------------------------------------------------ checks
    def _check(self) -> None:
        if not isinstance(self.n_states, (int, np.integer)) or self.n_states < 1:
            raise UserInputError(f"the number of states must be a positive integer, got {self.n_states!r}")
        if not isinstance(self.n_restarts, (int, np.integer)) or self.n_restarts < 1:
            raise UserInputError(f"the number of restarts must be at least 1, got {self.n_restarts!r}")
        if not isinstance(self.max_iter, (int, np.integer)) or self.max_iter < 1:
            raise UserInputError(f"the iteration cap must be at least 1, got {self.max_iter!r}")
        if not (self.smoothing >= 0 and np.isfinite(self.smoothing)):
            raise UserInputError(f"the smoothing must be a finite number >= 0, got {self.smoothing!r}")
        if np.isnan(self.tol):
            raise UserInputError("the tolerance must be a number, got nan")

    # -------------------------------------------------------------- parameters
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

    def _explicit_start(self, n_obs: int, n_act: int):
        init = self.init
        if isinstance(init, FSCModel):
            init = (init.initial, init.psi, init.eta)
        initial, psi, eta = validate_parameters("<init>", n_obs, n_act, *init)
        if psi.shape[0] != self.n_states:
            raise UserInputError(
                f"<init>: the start has {psi.shape[0]} states, the learner {self.n_states}"
            )
        return initial.copy(), psi.copy(), eta.copy()

    def _m_step(self, s: _Stats):
        alpha = float(self.smoothing)
        initial = _normalise(s.initial + alpha)
        psi = _normalise(s.psi + alpha)
        if self.tied_transitions:
            trans = _normalise(s.eta.sum(axis=1) + alpha)  # (K, O, K)
            eta = np.repeat(trans[:, None], s.eta.shape[1], axis=1)
        else:
            eta = _normalise(s.eta + alpha)
        return initial, psi, eta

    # ------------------------------------------------------------------- EM
    def _em(self, params, groups: list[_Group], n_steps: int) -> RestartResult:
        initial, psi, eta = params
        monitor = ConvergenceMonitor(self.tol, self.max_iter, n_steps)
        while not monitor.converged:
            stats = _forward_backward(initial, psi, eta, groups)
            monitor.report(stats.log_likelihood)
            initial, psi, eta = self._m_step(stats)
        final = _forward_backward(initial, psi, eta, groups, stats=False).log_likelihood
        return RestartResult(
            log_likelihood=final,
            n_iter=monitor.iter,
            converged=monitor.gain_converged,
            history=monitor.history,
            initial=initial,
            psi=psi,
            eta=eta,
        )

    def fit(self, data: EpisodeSet) -> BaumWelch:
        check_episode_set(data)
        self._check()
        n_obs, n_act = data.n_observations, data.n_actions
        groups = _prepare(data, self.merge_duplicates, self.n_states)
        n_steps = data.n_steps
        if self.init is not None:
            starts = [self._explicit_start(n_obs, n_act)]
        else:
            rng = np.random.default_rng(self.seed)
            starts = [self._random_start(rng, n_obs, n_act) for _ in range(self.n_restarts)]
        self.restarts_ = [self._em(start, groups, n_steps) for start in starts]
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
        groups = _prepare(data, True, m.n_states)
        return _forward_backward(m.initial, m.psi, m.eta, groups, stats=False).log_likelihood


def e_step_log_likelihood(model: FSCModel, data: EpisodeSet) -> float:
    """The forward pass's log-likelihood of ``data`` under ``model`` (the E-step's number)."""
    groups = _prepare(data, False, model.n_states)
    return _forward_backward(model.initial, model.psi, model.eta, groups, stats=False).log_likelihood
