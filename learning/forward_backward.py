"""The forward-backward pass of a finite-state controller, vectorised over episodes: the one
implementation that Baum-Welch's E-step and the controller's likelihood share.

The controller (``learning.fsc``): s_1 ~ initial[o_1], a_i ~ psi[s_i], s_{i+1} ~ eta[s_i, a_i,
o_{i+1}]; the likelihood is Pr(a_1..a_n | o_1..o_n). Episodes of (about) the same length are
handled together in time-major arrays of shape (L, E, K), shorter ones padded with identity steps,
the Python loop running over the L steps only; identical episodes are merged and weighted by their
count (exact).

The mode controller (``learning.baum_welch.ModeControllerEM``: in mode s, perceiving o, a ~ pi[s,
o] and s' ~ T[s, o, a]) is an FSC of K |O| states of which only the K paired with the current
observation can be occupied; :func:`mode_forward_backward` runs the same passes over its K modes
alone (|O|^2 times less work per step), with the step matrices looked up by (o, a, o', a').
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import sparse

from learning.episodes import EpisodeSet
from learning.errors import UserInputError

#: Episodes x steps x K x K floats handled in one block of the E-step (bounds the memory).
_BLOCK_ELEMENTS = 1 << 22


@dataclass
class Stats:
    """Expected counts from one E-step."""

    log_likelihood: float
    initial: np.ndarray  # (O, K)
    psi: np.ndarray  # (K, A)
    eta: np.ndarray  # (K, A, O, K)


@dataclass
class Group:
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


def prepare_groups(data: EpisodeSet, merge_duplicates: bool, n_states: int, modes: bool = False,
                   runs: int = 1) -> list[Group]:
    """The episodes of ``data`` in groups of (about) one length, for a controller of ``n_states``
    states run from ``runs`` starts at once (which bound a block's memory). With ``modes`` the
    groups are the mode controller's (:func:`mode_forward_backward`): ``sum_act`` sums by
    (o_i, a_i), index o_i |A| + a_i, and ``code`` indexes (o_i, a_i, o_{i+1}, a_{i+1}) as
    ((o_i |A| + a_i) |O| + o_{i+1}) |A| + a_{i+1}."""
    n_obs, n_act = data.n_observations, data.n_actions
    n_codes = (n_obs * n_act if modes else n_act) * n_obs * n_act
    by_length: dict[int, list[np.ndarray]] = {}
    # the ids checked over all the steps at once (per episode it was most of a fit's time on
    # 10^6 steps of 3-step episodes), the first episode at fault named
    steps = data.steps()
    if len(steps) == 0:
        raise UserInputError("no steps to learn from: every episode is empty")
    ends = np.cumsum([len(e) for e in data.episodes])
    for column, n, what in ((0, n_obs, "observation"), (1, n_act, "action")):
        wrong = np.flatnonzero((steps[:, column] < 0) | (steps[:, column] >= n))
        if len(wrong):
            i = int(np.searchsorted(ends, wrong[0], side="right"))
            raise UserInputError(f"episode {i}: {what} id out of range 0..{n - 1}")
    repeats: dict[bytes, list] = {}
    for episode in data.episodes:
        if not len(episode):
            continue
        if merge_duplicates:  # counted first, so that only the distinct ones are laid out
            key = np.asarray(episode, dtype=np.int64).tobytes()
            if key in repeats:
                repeats[key][1] += 1
                continue
            repeats[key] = [episode, 1]
        by_length.setdefault(len(episode), []).append(episode)
    counts = {id(e): n for e, n in repeats.values()}
    groups = []
    for bucket in _buckets(list(by_length)):
        length = bucket[0]
        episodes = [e for n in bucket for e in by_length[n]]
        x = np.full((len(episodes), length, 2), -1, dtype=np.int64)  # -1: padding
        for j, e in enumerate(episodes):
            x[j, : len(e)] = e
        if merge_duplicates:
            # sorted as before the count came first (the same sums in the same order)
            x, inverse = np.unique(x.reshape(len(x), 2 * length), axis=0, return_inverse=True)
            x = x.reshape(len(x), length, 2)
            weight = np.bincount(inverse.ravel(), weights=[counts[id(e)] for e in episodes], minlength=len(x))
        else:
            weight = np.ones(len(x))
        # Blocks of episodes so that the (L, E, K, K) arrays stay bounded in memory.
        block = max(1, _BLOCK_ELEMENTS // (length * n_states * n_states * runs))
        for start in range(0, len(x), block):
            part = x[start : start + block]
            real = part[:, :, 0].T >= 0  # (L, E)
            obs = np.ascontiguousarray(np.where(real, part[:, :, 0].T, 0))
            act = np.ascontiguousarray(np.where(real, part[:, :, 1].T, 0))
            w = weight[start : start + block]
            emit = obs * n_act + act if modes else act
            code = (emit[:-1] * n_obs + obs[1:]) * n_act + act[1:]
            code = np.where(real[1:], code, n_codes)
            groups.append(Group(
                obs=obs, act=act, weight=w, code=code,
                sum_init=_one_hot_sum(obs[0], w, n_obs),
                sum_act=_one_hot_sum(emit, w[None, :] * real, n_obs * n_act if modes else n_act),
                sum_code=_one_hot_sum(np.minimum(code, n_codes - 1), w[None, :] * real[1:], n_codes),
            ))
    return groups


#: The passes normalise every this many steps (and at the last one); see _passes.
_RENORMALISE_EVERY = 8
#: A normalising constant below this sends the group through the step-by-step careful pass.
_SAFE_SCALE = 1e-200


def _passes(w_table: np.ndarray, w_table_t: np.ndarray, code: np.ndarray, first: np.ndarray,
            every: int, backward: bool):
    """Forward and backward passes of one group, run together, one step at a time: ``code``
    (L-1, N) indexes the step matrices in ``w_table``, ``first`` (N, K) is alpha_1 unnormalised.

    alpha_1 = ``first`` / c_1 and alpha_{i+1} = alpha_i M_i / c_{i+1}; beta_L = 1 and
    beta_i = M_i beta_{i+1} / d_i. Rows are normalised every ``every`` steps (c = d = 1 elsewhere)
    and at the last one: any positive scale factors keep the passes exact (the products telescope),
    and a normalising constant >= _SAFE_SCALE bounds everything in between (unnormalised sums
    only decrease). The backward pass has its own scale factors d, so it does not wait for the
    forward one: step t computes alpha_{t+1} and beta_{L-t} in one batched product over the
    stacked (2E, K) rows, with the transposed matrices M^T for the beta half.

    Returns alpha (L, N, K), beta (L, N, K) or None, and c (L, N): sum_i log c_i is the
    log-likelihood.
    """
    length, (n, k) = code.shape[0] + 1, first.shape
    rows = 2 * n if backward else n
    mats = np.empty((length - 1, rows, k, k))
    np.take(w_table, code, axis=0, out=mats[:, :n])
    if backward:  # M_{L-1-t}^T at step t
        np.take(w_table_t, code[::-1], axis=0, out=mats[:, n:])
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
        return _passes(w_table, w_table_t, code, first, 1, backward)
    alpha = state[:, :n]
    beta = state[::-1, n:] if backward else None
    return alpha, beta, scale[:, :n]


def _group_counts(w_table: np.ndarray, w_table_t: np.ndarray, g: Group, code: np.ndarray, first: np.ndarray,
                  stats: bool, n_code: np.ndarray):
    """One group's passes (:func:`_passes`) for R runs side by side (columns r E + e: ``code``
    (L-1, R E) and ``first`` (R E, K); ``g.code`` itself for one run) and, with ``stats``, their
    posteriors: returns the log-likelihood of each run (R,) and gamma (L E, R K) (None without
    ``stats``), and adds to ``n_code`` (C, R, K, K) the sums by code of the outer products
    alpha_i ⊗ beta_{i+1} / (c_{i+1} z_{i+1}), which times W are the xi counts (see
    :func:`forward_backward`)."""
    length, n = g.obs.shape
    k = first.shape[1]
    runs = first.shape[0] // n
    alpha, beta, scale = _passes(w_table, w_table_t, code, first, _RENORMALISE_EVERY, stats)
    totals = (np.log(scale).reshape(length, runs, n) @ g.weight).sum(axis=0)
    if not stats:
        return totals, None
    # posteriors: gamma_i = alpha_i beta_i / z_i; xi_i = alpha_i(s) M_i(s, s') beta_{i+1}(s')
    # over c_{i+1} z_{i+1}, since sum_s' (alpha_i M_i)(s') beta_{i+1}(s') = c_{i+1} z_{i+1}
    prod = alpha * beta
    z = prod @ np.ones(k)
    z = np.where(z > 0, z, np.inf)  # 0 only where the episode is impossible
    # the runs side by side in the columns, so that each sum over positions is one product
    gamma = (prod / z[:, :, None]).reshape(length, runs, n, k).transpose(0, 2, 1, 3).reshape(length * n, runs * k)
    if length > 1:
        right = (beta[1:] / (scale[1:] * z[1:])[:, :, None]).reshape(length - 1, runs, n, k)
        left = alpha[:-1].reshape(length - 1, runs, n, k)
        for s in range(k):  # sum of the outer products alpha_i ⊗ right_i, row s at a time
            outer = (left[..., s : s + 1] * right).transpose(0, 2, 1, 3).reshape((length - 1) * n, runs * k)
            n_code[:, :, s, :] += (g.sum_code @ outer).reshape(-1, runs, k)
    return totals, gamma


def _with_identity(w_table: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The step matrices with the identity appended (the code of a padded step), and transposed."""
    w_table = np.concatenate([w_table, np.eye(w_table.shape[1])[None]])
    return w_table, np.ascontiguousarray(w_table.transpose(0, 2, 1))


def forward_backward(
    initial: np.ndarray, psi: np.ndarray, eta: np.ndarray, groups: list[Group], stats: bool = True
) -> Stats:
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
    n_code = np.zeros((len(w_table), 1, k, k))
    w_table, w_table_t = _with_identity(w_table)
    n_init = np.zeros((n_obs, k))
    n_psi = np.zeros((n_act, k))
    total = 0.0
    with np.errstate(divide="ignore", invalid="ignore", over="ignore", under="ignore"):
        for g in groups:
            n = g.obs.shape[1]
            first = initial[g.obs[0]] * psi.T[g.act[0]]
            log_likelihood, gamma = _group_counts(w_table, w_table_t, g, g.code, first, stats, n_code)
            total += float(log_likelihood[0])
            if stats:
                n_init += g.sum_init @ gamma[:n]
                n_psi += g.sum_act @ gamma
    # xi summed by (a, o', a') is W ⊙ (sum of the outer products); summing a' gives the eta counts.
    n_eta = (n_code[:, 0] * w_table[:-1]).reshape(n_act, n_obs, n_act, k, k).sum(axis=2)
    return Stats(
        log_likelihood=total,
        initial=n_init,
        psi=n_psi.T,
        eta=n_eta.transpose(2, 0, 1, 3),
    )


@dataclass
class ModeStats:
    """Expected counts of the mode controller from one E-step (:func:`mode_forward_backward`)."""

    log_likelihood: float
    b0: np.ndarray  # (K,) first modes
    pi: np.ndarray  # (K, O, A) actions in (mode, observation)
    T: np.ndarray  # (K, O, A, K) moves


def mode_forward_backward(b0: np.ndarray, pi: np.ndarray, T: np.ndarray, groups: list[Group],
                          stats: bool = True) -> ModeStats:
    """:func:`forward_backward` of the mode controller over its K modes, on groups prepared with
    ``modes=True``: M_i(s, s') = T[s, o_i, a_i, s'] pi[s', o_{i+1}, a_{i+1}], looked up in the table
    W of the |O| |A| |O| |A| possible ones, and alpha_1 = b0 * pi[:, o_1, a_1]. The counts: gamma_1
    summed for b0, gamma_i by (o_i, a_i) for pi, and xi_i by (o_i, a_i) for T (W times the sums of
    the outer products by (o_i, a_i, o_{i+1}, a_{i+1}), summed over (o_{i+1}, a_{i+1})). Equal to
    :func:`forward_backward` on the controller laid out as an FSC of K |O| states, in K^2 rather
    than (K |O|)^2 work per step. One run of :func:`mode_forward_backward_runs`."""
    return mode_forward_backward_runs([(b0, pi, T)], groups, stats)[0]


#: Step matrices (L x R E x K x K floats) of the runs handled side by side in one pass: beyond
#: this many the arrays leave the cache and side by side is slower than one run at a time.
_RUNS_ELEMENTS = 1 << 14


def mode_forward_backward_runs(params: list[tuple[np.ndarray, np.ndarray, np.ndarray]], groups: list[Group],
                               stats: bool = True) -> list[ModeStats]:
    """:func:`mode_forward_backward` of several mode controllers ``params`` (b0, pi, T) of one
    size on the same groups at once, one :class:`ModeStats` each: their step tables stacked, run
    r's codes offset by r C, and the passes run over R E rows (the runs side by side).

    Why together: on the short episodes EM meets most (3-step obstacle episodes, a hundred
    distinct ones) a pass is a few array operations of a few hundred numbers, and their fixed
    cost, not the arithmetic, is the E-step's time; the restarts of one fit share it."""
    runs = len(params)
    k, n_obs, n_act = params[0][1].shape
    n_emit = n_obs * n_act
    n_codes = n_emit * n_emit
    tables = [(T.transpose(1, 2, 0, 3)[:, :, None, None, :, :]
               * pi.transpose(1, 2, 0)[None, None, :, :, None, :]).reshape(n_codes, k, k) for _, pi, T in params]
    w_table, w_table_t = _with_identity(np.concatenate(tables))  # the identity at R C
    first_table = np.concatenate([(b0[None, None, :] * pi.transpose(1, 2, 0)).reshape(n_emit, k)
                                  for b0, pi, _ in params])
    n_code = np.zeros((n_codes, runs, k, k))
    n_b0 = np.zeros(runs * k)
    n_pi = np.zeros((n_emit, runs * k))
    totals = np.zeros(runs)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore", under="ignore"):
        for g in groups:
            length, n = g.obs.shape
            chunk = max(1, _RUNS_ELEMENTS // (length * n * k * k))
            emit = g.obs[0] * n_act + g.act[0]
            padded = (g.code == n_codes)[:, None, :]  # the identity's code, shared by the runs
            for r0 in range(0, runs, chunk):  # runs r0 .. r1 - 1 side by side
                r1 = min(runs, r0 + chunk)
                offsets = np.arange(r0, r1)[:, None]
                first = first_table[(offsets * n_emit + emit).ravel()]
                code = np.where(padded, runs * n_codes, g.code[:, None, :] + offsets * n_codes)
                code = code.reshape(length - 1, (r1 - r0) * n)
                log_likelihood, gamma = _group_counts(w_table, w_table_t, g, code, first, stats, n_code[:, r0:r1])
                totals[r0:r1] += log_likelihood
                if stats:
                    n_b0[r0 * k:r1 * k] += g.weight @ gamma[:n]
                    n_pi[:, r0 * k:r1 * k] += g.sum_act @ gamma
    out = []
    for r in range(runs):
        n_T = (n_code[:, r] * tables[r]).reshape(n_obs, n_act, n_emit, k, k).sum(axis=2)
        out.append(ModeStats(
            log_likelihood=float(totals[r]),
            b0=n_b0[r * k:(r + 1) * k],
            pi=n_pi[:, r * k:(r + 1) * k].reshape(n_obs, n_act, k).transpose(2, 0, 1),
            T=n_T.transpose(2, 0, 1, 3),
        ))
    return out


def forward_log_likelihood(initial: np.ndarray, psi: np.ndarray, eta: np.ndarray, data: EpisodeSet,
                           floor: float = 1e-300) -> float | None:
    """Sum of log Pr(a_i | h_i, o_i) over the episodes by the forward pass alone, or ``None`` when
    some step's probability is at or below ``floor`` (there the filter's fallbacks decide, see
    ``FSCModel``). With the rows normalised at every step, the scale factors are exactly the
    per-step predictive probabilities."""
    if data.n_steps == 0:
        return 0.0
    groups = prepare_groups(data, True, psi.shape[0])
    k, n_act = psi.shape
    n_obs = initial.shape[0]
    w_table, _ = _with_identity((eta.transpose(1, 2, 0, 3)[:, :, None, :, :] * psi.T[None, None, :, None, :])
                                .reshape(n_act * n_obs * n_act, k, k))
    total = 0.0
    with np.errstate(divide="ignore", invalid="ignore", over="ignore", under="ignore"):
        for g in groups:
            first = initial[g.obs[0]] * psi.T[g.act[0]]
            _, _, scale = _passes(w_table, w_table, g.code, first, 1, False)
            if not np.all(scale > floor):
                return None
            total += float((np.log(scale) @ g.weight).sum())
    return total
