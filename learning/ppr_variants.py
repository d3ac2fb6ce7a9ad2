"""PPR learning through a finite-memory controller, converted exactly into a PPR.

The counting estimator of :mod:`learning.policy_matrix` estimates P(t | h) for every history h of
the prefix tree; on long episodes (pathfinding: 20 to 40 steps, every history after the first few steps
unique) almost every row of that matrix comes from one sample. This variant estimates the policy
through a model with few parameters instead, then writes that model *exactly* as a PPR:

1. A controller is learned. :class:`ContextController` (the default, no EM): the controller
   state after a history is its longest suffix of at most ``order`` steps (o, a) seen at least
   ``min_count`` times in the training data (optionally, a suffix reaching back to the reset point
   is kept apart from the same steps later in an episode); Pr(a | state, o) is the count estimate
   smoothed toward the next shorter context (Dirichlet back-off, ``smoothing`` pseudo-counts, the
   empty context toward uniform), mixed with a share ``floor`` of the uniform distribution. A
   context may instead remember the observations of its steps alone (the memory of a teacher
   whose state is what it perceived). These five choices come from K-fold cross-validation over
   episodes: the simplest model within ``margin`` nats of the best held-out log-likelihood.
   Where the same folds prefer it, the episodes that begin with one step get a controller of
   their own (:func:`first_step_machine`: the task a first action tells, remembered for the
   whole episode). Alternatively any :class:`~learning.fsc.FSCModel` (e.g. from Baum-Welch,
   :func:`fsc_to_ppr`).
2. The controller is a linear model of the policy: a state vector x(h) (one-hot over contexts, or
   for an FSC a distribution over (controller state, last action) plus a start state) and
   operators A_oa with Pr(a | h, o) = 1' A_oa x(h) and x(h o a) = A_oa x(h) / Pr(a | h, o). Every
   test t = o1 a1 ... ok ak has the vector u_t = A_o1a1' ... A_okak' 1 with P(t | h) = u_t' x(h),
   so the policy matrix is exact and of rank at most dim x.
3. Core tests by Algorithm 1 on that exact matrix: start from the empty test, extend every core
   test q by every (o, a) into o a q (u_oaq = A_oa' u_q); the candidate whose column, restricted
   to the span of the reachable states, keeps the largest residual against the core columns
   enters next (column pivoting), until no residual entry exceeds ``tol``. m_oa and m_oaq solve
   the exact linear systems. The PPR then predicts what the controller predicts, to rounding and
   ``tol`` (tests hold it to 1e-9; on pathfinding, where the smoothed contexts make the exact
   matrix ill-conditioned, agreement is 1e-6 or better, docs/ppr-variants.md). A conversion cut
   at ``max_core_tests`` weighs each state by its training visits (:meth:`ContextPPRLearner.to_ppr`).

Observations that the data never show share one "unseen" id while learning (the controller
predicts the uniform distribution for them and forgets its context); their PPR rows are copies.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import solve_triangular

from learning.episodes import EpisodeSet, check_episode_set
from learning.errors import UserInputError
from learning.fsc import FSCModel
from learning.metrics import quadratic_score
from learning.ppr import PPRModel

#: Largest residual entry below which a test column counts as dependent (exact data).
TOLERANCE = 1e-7
#: Seed of the fixed assignment of episodes to cross-validation folds.
FOLD_SEED = 0
#: What a context may remember of each step: the step (o, a), or its observation alone.
MEMORIES = ("steps", "observations")


# ------------------------------------------------------------------------- the exact conversion


class LinearPolicy:
    """A policy as a linear model over a state vector x of dimension ``dim``.

    ``apply_t(o, a, u)`` returns A_oa' u (the column of the test o a t from the column ``u`` of
    t); ``x0`` is the state at a reset point; ``basis`` (dim, r), orthonormal columns spanning
    the reachable states, or None when every coordinate is reachable; ``scale`` (dim,), with no
    ``basis``, the weight of each coordinate's entries in the conversion's pivot and least
    squares (their square roots' scale; None: all alike), which matters only where the
    conversion is cut (:func:`linear_to_ppr`'s ``max_core_tests``).
    """

    def __init__(self, n_obs: int, n_act: int, x0: np.ndarray, apply_t, basis: np.ndarray | None = None,
                 scale: np.ndarray | None = None):
        if basis is not None and scale is not None:
            raise ValueError("a basis or a scale, not both")
        self.n_obs, self.n_act = n_obs, n_act
        self.x0 = np.asarray(x0, dtype=np.float64)
        self.apply_t = apply_t
        self.basis = basis
        self.scale = None if scale is None else np.asarray(scale, dtype=np.float64)

    def restrict(self, u: np.ndarray) -> np.ndarray:
        if self.scale is not None:
            return self.scale.reshape((-1,) + (1,) * (u.ndim - 1)) * u
        return u if self.basis is None else self.basis.T @ u


def _max_abs(R: np.ndarray) -> np.ndarray:
    """The largest |entry| of each row (without an |R| copy)."""
    return np.maximum(R.max(axis=1), -R.min(axis=1))


def _project_out(R: np.ndarray, e: np.ndarray, size: np.ndarray, block: int = 256) -> None:
    """``R -= outer(R e, e)`` in place and ``size`` the rows' largest |entry| after it, a block of
    rows at a time: the same arithmetic per entry as the whole-array expression, in passes that
    stay in the cache (the residuals of a cut conversion are thousands of candidates by thousands
    of states)."""
    for i in range(0, len(R), block):
        part = R[i:i + block]
        part -= np.outer(part @ e, e)
        size[i:i + block] = _max_abs(part)


def linear_to_ppr(lin: LinearPolicy, tol: float = TOLERANCE, max_core_tests: int | None = None):
    """Core tests (compact ids), initial, m_oa, m_oaq of the PPR equal to ``lin``.

    Algorithm 1 on the exact policy matrix, with pivoting: the candidates are the extensions
    o a q of the core tests found so far; the one whose column keeps the largest residual after
    projection on the core columns enters next (column-pivoted Gram-Schmidt, which keeps the core
    columns well conditioned), until no residual exceeds ``tol`` (entries are probabilities, so an
    absolute tolerance per entry). With ``max_core_tests`` the discovery stops there (then the PPR
    is an approximation; None: the exact rank).
    """
    n_obs, n_act = lin.n_obs, lin.n_act
    ones = np.ones(len(lin.x0))
    tests: list[tuple[tuple[int, int], ...]] = [()]
    full = [ones]  # u_q over the state coordinates
    first = lin.restrict(ones)
    E = (first / np.linalg.norm(first))[None, :]  # orthonormal rows spanning the core columns
    cand_tests: list[tuple[tuple[int, int], ...]] = []
    cand_full: list[np.ndarray] = []
    # the residuals of the live candidates, rows of a buffer that grows by doubling (a copy of
    # every row per new core test was a third of the time), each row's largest |entry| and its
    # candidate. A residual whose largest entry is at most DEAD is dropped: its 2-norm is at most
    # sqrt(dim) times that, at most tol / 2, and projecting out more core columns never makes a
    # residual longer, so it could never be chosen nor stop the search (on whole routes a
    # quarter to nine tenths of the candidates; the same core tests, bit for bit)
    dead = tol / (2.0 * np.sqrt(len(first)))
    buffer = np.zeros((0, len(first)))
    rows = 0
    size = np.zeros(0)
    owner = np.zeros(0, np.int64)
    frontier = 0
    while True:
        if frontier < len(tests):  # the extensions of the newest core tests join the pool
            new_full, new_tests = [], []
            for q in range(frontier, len(tests)):
                for o in range(n_obs):
                    for a in range(n_act):
                        new_full.append(lin.apply_t(o, a, full[q]))
                        new_tests.append(((o, a),) + tests[q])
            V_new = lin.restrict(np.stack(new_full, axis=1)).T
            # classical Gram-Schmidt twice (Kahan: twice is enough). Matrix products, not einsum:
            # in einsum these products were a third of a whole route's fit, and BLAS's are 3 to 6
            # times faster on thousands of states; the bits then depend on the BLAS and its
            # threads, as other parts of a fit already did (the command line runs one BLAS thread)
            for _ in range(2):
                V_new = V_new - (V_new @ E.T) @ E
            new_size = _max_abs(V_new)
            live = np.flatnonzero(new_size > dead)
            if rows + len(live) > len(buffer):
                grown = np.zeros((max(2 * len(buffer), rows + len(live)), len(first)))
                grown[:rows] = buffer[:rows]
                buffer = grown
            buffer[rows:rows + len(live)] = V_new[live]
            rows += len(live)
            size = np.concatenate([size, new_size[live]])
            owner = np.concatenate([owner, len(cand_tests) + live])
            cand_full += new_full
            cand_tests += new_tests
            frontier = len(tests)
        if max_core_tests is not None and len(tests) >= max_core_tests:
            break
        R = buffer[:rows]
        best = int(np.argmax(size)) if rows else 0
        if not rows or size[best] <= tol:
            break
        r = R[best]
        for _ in range(2):  # re-orthogonalise
            r = r - (E @ r) @ E
        e = r / np.linalg.norm(r)
        E = np.concatenate([E, e[None, :]])
        tests.append(cand_tests[owner[best]])
        full.append(cand_full[owner[best]])
        _project_out(R, e, size)
        size[best] = 0.0
        keep = np.flatnonzero(size > dead)
        if len(keep) < 0.75 * rows:  # compact once a quarter of the rows is dead
            buffer[:len(keep)] = R[keep]
            rows = len(keep)
            size, owner = size[keep], owner[keep]
        else:
            R[best] = 0.0
    n = len(tests)
    V = lin.restrict(np.stack(full, axis=1))  # (r, N), full column rank
    Qb, Rb = np.linalg.qr(V)
    W = solve_triangular(Rb, Qb.T, check_finite=False)  # (N, r): the left inverse of V
    index = {t: k for k, t in enumerate(cand_tests)}
    initial = np.array([u @ lin.x0 for u in full])
    m_oaq = np.zeros((n_obs, n_act, n, n))
    for o in range(n_obs):
        for a in range(n_act):
            T = lin.restrict(np.stack([cand_full[index[((o, a),) + t]] for t in tests], axis=1))
            m_oaq[o, a] = (W @ T).T
    m_oa = m_oaq[:, :, 0].copy()
    initial = np.clip(initial, 0.0, 1.0)
    initial[0] = 1.0
    return tests, initial, m_oa, m_oaq


def _expand(tests, initial, m_oa, m_oaq, used, mapping, observations, actions) -> PPRModel:
    """The PPR in the full vocabulary from one over compact ids (the last compact id: unseen)."""
    full_tests = [[(int(used[o]), int(a)) for o, a in t] for t in tests]
    return PPRModel(observations, actions, full_tests, initial, m_oa[mapping], m_oaq[mapping], copy=False)


def _reachable_basis(n_obs: int, n_act: int, x0: np.ndarray, apply, tol: float = TOLERANCE) -> np.ndarray:
    """Orthonormal basis of span{x(h)}: the Krylov space of x0 under every A_oa."""
    basis = [x0 / np.linalg.norm(x0)]
    i = 0
    while i < len(basis):
        for o in range(n_obs):
            for a in range(n_act):
                v = apply(o, a, basis[i])
                norm = np.linalg.norm(v)
                if norm == 0.0:
                    continue
                r = v.copy()
                for _ in range(2):
                    for e in basis:
                        r -= (e @ r) * e
                if np.linalg.norm(r) > tol * norm:
                    basis.append(r / np.linalg.norm(r))
        i += 1
    return np.stack(basis, axis=1)


def fsc_to_ppr(model: FSCModel, observations: list[int] | None = None, tol: float = TOLERANCE,
               max_core_tests: int | None = None) -> PPRModel:
    """The PPR that predicts what the controller ``model`` predicts (SPEC section 4 semantics).

    The pre-observation state is x = [start, (s, a_prev) for every state s and last action]:
    A_oa maps the start to initial[o, s'] psi[s', a] at (s', a) and (s, a_prev) to
    eta[s, a_prev, o, s'] psi[s', a] at (s', a). ``observations`` restricts the observation ids
    used to search for core tests and to build the reachable space (default: all); the others
    get their exact m_oa, m_oaq all the same.
    (The controller's fall-back for an action it calls impossible is not linear; a PPR meets
    such a step with its own fall-back, eq. 4's reset.)
    """
    K, n_act = model.psi.shape
    n_all = model.n_observations
    obs_ids = list(range(n_all)) if observations is None else [int(o) for o in observations]
    dim = 1 + K * n_act
    psi = model.psi

    def forward(o: int, a: int, x: np.ndarray) -> np.ndarray:  # A_oa x
        w = x[0] * model.initial[o] + np.einsum("sb,sbt->t", x[1:].reshape(K, n_act),
                                                 model.eta[:, :, o, :])
        out = np.zeros(dim)
        out[1:].reshape(K, n_act)[:, a] = w * psi[:, a]
        return out

    def transpose(o: int, a: int, u: np.ndarray) -> np.ndarray:  # A_oa' u
        g = u[1:].reshape(K, n_act)[:, a] * psi[:, a]  # over s'
        out = np.empty(dim)
        out[0] = model.initial[o] @ g
        out[1:] = (model.eta[:, :, o, :] @ g).ravel()
        return out

    x0 = np.zeros(dim)
    x0[0] = 1.0
    basis = _reachable_basis(len(obs_ids), n_act, x0, lambda o, a, x: forward(obs_ids[o], a, x), tol)
    lin = LinearPolicy(len(obs_ids), n_act, x0, lambda o, a, u: transpose(obs_ids[o], a, u), basis)
    tests, initial, _, _ = linear_to_ppr(lin, tol, max_core_tests)
    tests_full = [tuple((obs_ids[o], a) for o, a in t) for t in tests]
    # parameters for every observation id, from the core tests' full vectors
    full = [np.ones(dim)]
    for t in tests_full[1:]:
        u = np.ones(dim)
        for o, a in reversed(t):
            u = transpose(o, a, u)
        full.append(u)
    V = np.stack([basis.T @ u for u in full], axis=1)
    pinv = np.linalg.pinv(V, rcond=1e-13)
    n = len(full)
    m_oaq = np.zeros((n_all, n_act, n, n))
    for o in range(n_all):
        for a in range(n_act):
            T = np.stack([transpose(o, a, u) for u in full], axis=1)  # (dim, N)
            m_oaq[o, a] = (pinv @ (basis.T @ T)).T
    m_oa = m_oaq[:, :, 0].copy()
    return PPRModel(model.observations, model.actions, [list(t) for t in tests_full], initial, m_oa, m_oaq)


def modes_to_ppr(b0: np.ndarray, pi: np.ndarray, T: np.ndarray, observations: list[str], actions: list[str],
                 ids: np.ndarray, tol: float = TOLERANCE) -> PPRModel:
    """The PPR that predicts what the mode controller (b0, pi, T) predicts
    (:class:`learning.baum_welch.ModeControllerEM`: in mode s, perceiving o, a ~ pi[s, o] and
    s' ~ T[s, o, a]), in the vocabulary ``observations`` x ``actions``: the controller's
    observation j is the id ``ids[j]``, and an id not among them gets zero parameters (a uniform
    prediction and eq. 4's restart, as the counting model gives an observation it never saw).

    The state before an observation is the mode's distribution, K numbers: x0 = b0 and
    (A_oa x)[s'] = sum_s x[s] pi[s, o, a] T[s, o, a, s']. Why not :func:`fsc_to_ppr` of the
    controller laid out as an FSC: its state has 1 + K |O| |A| numbers, and finding the
    reachable ones cost a third of EM's own time on short episodes (3-step obstacle episodes,
    40 conversions: 2.5 s against EM's 8 s)."""
    k, n_seen, n_act = pi.shape

    def forward(o: int, a: int, x: np.ndarray) -> np.ndarray:  # A_oa x
        return (x * pi[:, o, a]) @ T[:, o, a, :]

    def transpose(o: int, a: int, u: np.ndarray) -> np.ndarray:  # A_oa' u
        return pi[:, o, a] * (T[:, o, a, :] @ u)

    basis = _reachable_basis(n_seen, n_act, b0, forward, tol)
    tests, initial, m_oa, m_oaq = linear_to_ppr(LinearPolicy(n_seen, n_act, b0, transpose, basis), tol)
    ids = np.asarray(ids, dtype=np.int64)
    full_oa = np.zeros((len(observations),) + m_oa.shape[1:])
    full_oaq = np.zeros((len(observations),) + m_oaq.shape[1:])
    full_oa[ids], full_oaq[ids] = m_oa, m_oaq
    full_tests = [[(int(ids[o]), int(a)) for o, a in t] for t in tests]
    return PPRModel(observations, actions, full_tests, initial, full_oa, full_oaq)


# ------------------------------------------------------------------------- the context controller


ROOT = (False, ())
START = (True, ())


def _parent(c):
    flag, steps = c
    return (False, steps) if flag else (False, steps[1:])


class ContextTable:
    """Every context of every step of some distinct episodes, each numbered once.

    The contexts of step i of an episode with codes c (o * |A| + a) are the plain ones
    ``(False, c[i-j:i])`` for j = 0 .. min(i, order) (the empty one, ROOT, is number 0) and, for
    i <= order, the one that reaches the reset point, ``(True, c[:i])``. With
    ``observations_only`` a context remembers the observations of its steps alone (c = o), the
    memory of a teacher whose state is what it perceived; the counts still count (o, a). ``plain`` (steps,
    order + 1) and ``start`` (steps,) hold their numbers, -1 where a step has none.

    Numbers are assigned level by level without a loop over steps: the context of j steps is the
    one of j - 1 steps with the code j steps back in front, so ``np.unique`` over (number at
    j - 1, that code) numbers level j. ``keys`` are the contexts as tuples (one per context, for
    :class:`ContextController`). Counts of a set of the episodes are then one ``np.bincount``.
    """

    def __init__(self, episodes: list[np.ndarray], n_obs: int, n_act: int, order: int,
                 observations_only: bool = False) -> None:
        self.n_obs, self.n_act, self.order = n_obs, n_act, order
        lengths = np.array([len(e) for e in episodes], dtype=np.int64)
        self.begin = np.concatenate([[0], np.cumsum(lengths)])
        steps = np.concatenate(episodes) if episodes else np.zeros((0, 2), dtype=np.int64)
        n = len(steps)
        self.episode = np.repeat(np.arange(len(episodes)), lengths)
        self.position = np.arange(n) - self.begin[:-1][self.episode]
        self.obs, self.act = steps[:, 0].astype(np.int64), steps[:, 1].astype(np.int64)
        codes = self.obs * n_act + self.act
        self.codes = codes
        # what a context remembers of a step: (o, a), or o alone
        memory = self.obs if observations_only else codes
        code_list = memory.tolist()
        n_sym = n_obs if observations_only else n_obs * n_act
        self.plain = np.full((n, order + 1), -1, dtype=np.int64)
        self.plain[:, 0] = 0
        self.keys: list = [ROOT]
        level_id = np.zeros(n, dtype=np.int64)
        for j in range(1, order + 1):
            idx = np.flatnonzero(self.position >= j)
            if not len(idx):
                break
            _, first, inverse = np.unique(level_id[idx] * n_sym + memory[idx - j], return_index=True,
                                          return_inverse=True)
            level_id[idx] = inverse.ravel()
            self.plain[idx, j] = len(self.keys) + level_id[idx]
            self.keys.extend((False, tuple(code_list[s - j: s])) for s in idx[first].tolist())
        self.start = np.full(n, -1, dtype=np.int64)
        idx = np.flatnonzero(self.position <= order)
        if len(idx):
            whole = self.plain[idx, self.position[idx]]  # the plain context of the whole history
            uniq, inverse = np.unique(whole, return_inverse=True)
            self.start[idx] = len(self.keys) + inverse.ravel()
            self.keys.extend((True, self.keys[g][1]) for g in uniq.tolist())
        # every (step, context) pair once: the context's number and the step
        has = self.plain >= 0
        self._pair_step = np.concatenate([np.nonzero(has)[0], idx])
        self._pair_context = np.concatenate([self.plain[has], self.start[idx]])

    @property
    def n_contexts(self) -> int:
        return len(self.keys)

    def counts(self, weights: np.ndarray) -> np.ndarray:
        """(contexts, |O|, |A|): how often each context was followed by each step, each distinct
        episode counted ``weights[episode]`` times (sums of whole numbers: exact in any order)."""
        w = np.asarray(weights, dtype=np.float64)[self.episode[self._pair_step]]
        keep = w > 0
        n_sym = self.n_obs * self.n_act
        flat = self._pair_context[keep] * n_sym + self.codes[self._pair_step[keep]]
        return np.bincount(flat, weights=w[keep], minlength=self.n_contexts * n_sym).reshape(
            self.n_contexts, self.n_obs, self.n_act)

    def as_dict(self, counts: np.ndarray) -> dict:
        """The contexts that occur (and ROOT) with their counts, as :class:`ContextController`
        takes them."""
        seen = counts.sum(axis=(1, 2)) > 0
        seen[0] = True
        return {self.keys[g]: counts[g] for g in np.flatnonzero(seen).tolist()}

    def held_out_log_likelihood(self, others: np.ndarray, held: list[int], weights: np.ndarray, orders,
                                smoothings, min_counts, starts=(True, False), floor: float = 0.0,
                                per_step: bool = False) -> np.ndarray:
        """Log-likelihood of the distinct episodes ``held`` (each ``weights[episode]`` times)
        under the back-off predictor of every order, smoothing, minimum count and use of start
        contexts, an array of that shape, from the counts ``others`` of other episodes. With
        ``per_step``, each step's own log-probability instead (unweighted), on one more last axis
        over the steps of ``held`` in order (for a few choices: that axis is as long as them).

        Each held-out step's chain is its contexts that ``others`` saw (the empty one up, then
        the one reaching the reset point; counts only fall along it, so the known ones come
        first); the back-off along it is then done for all steps at once.
        """
        n_act, kmax = self.n_act, self.order
        held = np.asarray(held, dtype=np.int64)
        steps = (np.concatenate([np.arange(self.begin[u], self.begin[u + 1]) for u in held.tolist()])
                 if len(held) else np.zeros(0, dtype=np.int64))
        out = np.zeros((len(orders), len(smoothings), len(min_counts), len(starts)) + ((len(steps),) if per_step else ()))
        if not len(steps):
            return out
        total = others.sum(axis=(1, 2))
        seen = total > 0
        seen[0] = True  # the empty context is always known (it backs off to uniform)
        plain = self.plain[steps]
        known = (plain >= 0) & seen[np.maximum(plain, 0)]
        n_plain = np.cumprod(known, axis=1).sum(axis=1)
        start = self.start[steps]
        marked = (start >= 0) & seen[np.maximum(start, 0)]
        length = n_plain + marked
        levels = kmax + 2
        chain = np.concatenate([plain, np.zeros((len(steps), 1), dtype=np.int64)], axis=1)
        chain[np.arange(len(steps)), n_plain] = np.where(marked, start, 0)
        inside = np.arange(levels)[None, :] < length[:, None]
        ctx = np.where(inside, chain, 0)
        obs = self.obs[steps]
        N = np.where(inside[:, :, None], others[ctx, obs[:, None]], 0.0)
        T = np.where(inside, total[ctx], 0.0)
        position, action = self.position[steps], self.act[steps]
        weight = np.asarray(weights, dtype=np.float64)[self.episode[steps]]
        n_steps = len(steps)
        idx = np.arange(n_steps)
        unmarked = length - marked
        last_seen = T[idx, length - 1]
        level = np.arange(1, levels)
        # which level each step backs off to, and where its start context is used, per minimum
        # count and order: the smoothing does not change them. (orders, steps) per minimum count
        k_of = np.asarray(orders, dtype=np.int64)[:, None]
        backoff = []
        for m in min_counts:
            # the chain is a path from the empty context, counts decrease along it
            depth = np.cumprod((T[:, 1:] >= m) & (level[None, :] < unmarked[:, None]), axis=1).sum(axis=1)
            use = marked & (position <= k_of) & (last_seen >= m) & (depth >= position)
            backoff.append((np.minimum(depth, k_of), use))
        N_levels = [N[:, lv] for lv in range(levels)]
        N_sums = [n.sum(axis=1, keepdims=True) for n in N_levels]
        inside_levels = [(lv < length)[:, None] for lv in range(levels)]
        for si, beta in enumerate(smoothings):
            p = np.full((n_steps, n_act), 1.0 / n_act)
            vals = np.empty((n_steps, levels))
            for lv in range(levels):
                p = np.where(inside_levels[lv], (N_levels[lv] + beta * p) / (N_sums[lv] + beta), p)
                vals[:, lv] = (1.0 - floor) * p[idx, action] + floor / n_act
            logs = np.log(np.maximum(vals, 1e-12))
            if per_step:
                for mi, (chosen, use) in enumerate(backoff):
                    out[:, si, mi, 1] = logs[idx, chosen]
                    out[:, si, mi, 0] = np.where(use, logs[idx, length - 1], logs[idx, chosen])
                continue
            weighted_deepest = weight * logs[idx, length - 1]
            for mi, (chosen, use) in enumerate(backoff):
                # one row of steps per order, each summed alone (pairwise, as a 1-D sum is)
                plain_logs = weight * logs[idx, chosen]
                out[:, si, mi, 1] += plain_logs.sum(axis=1)
                out[:, si, mi, 0] += np.where(use, weighted_deepest, plain_logs).sum(axis=1)
        return out


def _distinct(groups: list[list[np.ndarray]]) -> tuple[list[np.ndarray], list[list[int]], np.ndarray]:
    """The distinct episodes of all groups (short episodes repeat a lot), each group's distinct
    episodes in the order they first occur in it, and (distinct, groups) copies per group."""
    index: dict = {}
    distinct: list[np.ndarray] = []
    order: list[list[int]] = []
    copies: list[dict] = []
    for group in groups:
        seen: dict = {}
        for e in group:
            key = e.tobytes()
            u = index.get(key)
            if u is None:
                u = index[key] = len(distinct)
                distinct.append(e)
            seen[u] = seen.get(u, 0) + 1
        order.append(list(seen))
        copies.append(seen)
    weights = np.zeros((len(distinct), len(groups)))
    for g, seen in enumerate(copies):
        for u, k in seen.items():
            weights[u, g] = k
    return distinct, order, weights


def _smoothed(counts: dict, smoothing: float, n_act: int) -> dict:
    """Pr(a | context, o) for every context (Dirichlet back-off toward the parent context)."""
    probs: dict = {}
    for c in sorted(counts, key=lambda c: (len(c[1]), c[0])):
        n = counts[c]
        base = np.full(n.shape, 1.0 / n_act) if c == ROOT else probs[_parent(c)]
        probs[c] = (n + smoothing * base) / (n.sum(axis=1, keepdims=True) + smoothing)
    return probs


class ContextController:
    """The fitted finite-memory controller: contexts, their predictions, their transitions.

    ``states`` lists the contexts (``(reaches the reset point, steps)``, steps as codes
    o * |A| + a over compact observation ids); ``probs`` (S, |O|, |A|); ``next`` (S, |O| |A|) the
    state after a step; ``start`` the state at a reset point.
    """

    def __init__(self, counts: dict, smoothing: float, order: int, n_obs: int, n_act: int,
                 min_count: int = 1, starts: bool = True, floor: float = 0.0,
                 observations_only: bool = False) -> None:
        # Contexts seen at least min_count times: still closed under taking prefixes and suffixes.
        counts = {c: n for c, n in counts.items()
                  if c == ROOT or (len(c[1]) <= order and n.sum() >= min_count and (starts or not c[0]))}
        probs = _smoothed(counts, smoothing, n_act)
        self.states = sorted(probs, key=lambda c: (len(c[1]), c[0], c[1]))
        index = {c: i for i, c in enumerate(self.states)}
        # a share ``floor`` of uniform: no action is ever (nearly) impossible, which keeps the
        # PPR's division by Pr(o a | h) (eq. 4) from amplifying rounding errors
        self.probs = (1.0 - floor) * np.stack([probs[c] for c in self.states]) + floor / n_act
        self.n_obs, self.n_act, self.order = n_obs, n_act, order
        self.start = index.get(START, index[ROOT])
        nxt = self._transitions(index, n_obs if observations_only else n_obs * n_act)
        # a context of observations alone goes where the observation sends it, whatever the action
        self.next = np.repeat(nxt, n_act, axis=1) if observations_only else nxt

    def _transitions(self, index: dict, n_sym: int) -> np.ndarray:
        """(S, n_sym): the state after each step x (a context's code of it), the longest context
        of the history c x. With
        e(c, x) the context c x (cut to ``order`` steps, where it forgets the reset point):
        next(c, x) = e(c, x) when that is a context, else next(parent(c), x). Parents come first
        in ``states``; a context of ``order`` steps has e(c, x) = e(parent(c), x), so its row is
        its parent's, and a shorter one differs from its parent's only at its own children."""
        children: dict = {}
        for j, (flag, steps) in enumerate(self.states):
            if steps:
                children.setdefault((flag, steps[:-1]), []).append((steps[-1], j))
        nxt = np.empty((len(self.states), n_sym), dtype=np.int64)
        for i, c in enumerate(self.states):
            if c == ROOT:
                nxt[i] = index[ROOT]
                if self.order:
                    for x, j in children.get(ROOT, ()):
                        nxt[i, x] = j
                continue
            nxt[i] = nxt[index[_parent(c)]]
            if len(c[1]) < self.order:
                for x, j in children.get(c, ()):
                    nxt[i, x] = j
        return nxt

    def to_linear(self) -> LinearPolicy:
        n_act = self.n_act

        def apply_t(o: int, a: int, u: np.ndarray) -> np.ndarray:
            return self.probs[:, o, a] * u[self.next[:, o * n_act + a]]

        x0 = np.zeros(len(self.states))
        x0[self.start] = 1.0
        return LinearPolicy(self.n_obs, n_act, x0, apply_t, None)

    def predict_episode(self, episode: np.ndarray) -> np.ndarray:
        """Predictions along one episode over compact ids (for checks)."""
        s, out = self.start, []
        for o, a in np.asarray(episode).tolist():
            out.append(self.probs[s, o])
            s = self.next[s, o * self.n_act + a]
        return np.array(out)

    def node_predictions(self, tree, mapping: np.ndarray) -> np.ndarray:
        """``(M, |A|)``: the prediction for the step into every node h o a of a
        :class:`PrefixTree` over full observation ids (``mapping``: full id -> compact id);
        uniform at the root, which no step enters."""
        state = np.full(tree.n_nodes, self.start, dtype=np.int64)
        out = np.full((tree.n_nodes, self.n_act), 1.0 / self.n_act)
        o, a = mapping[tree.obs], tree.act
        for d in range(1, int(tree.depth.max(initial=0)) + 1):  # parents before children
            idx = np.flatnonzero(tree.depth == d)
            s = state[tree.parent[idx]]
            out[idx] = self.probs[s, o[idx]]
            state[idx] = self.next[s, o[idx] * self.n_act + a[idx]]
        return out

    def node_scores(self, tree, mapping: np.ndarray) -> np.ndarray:
        """The quadratic score (:func:`learning.metrics.quadratic_score`) of the prediction for the
        step into every node of ``tree`` (:meth:`node_predictions`); 0 at the root. The same
        quantity as :func:`learning.tree_filter.node_scores` for a PPR."""
        out = quadratic_score(self.node_predictions(tree, mapping), tree.act)
        out[0] = 0.0
        return out

    def minimised(self) -> ContextController:
        """Contexts with the same predictions and the same successors merged (Moore's partition
        refinement): the same policy on fewer states, so a cheaper conversion (same rank)."""
        S = len(self.states)
        _, block = np.unique(np.round(self.probs.reshape(S, -1), 12), axis=0, return_inverse=True)
        block = block.ravel()
        while True:
            _, new = np.unique(np.concatenate([block[:, None], block[self.next]], axis=1), axis=0,
                               return_inverse=True)
            new = new.ravel()
            if new.max() == block.max():
                break
            block = new
        rep = np.zeros(int(block.max()) + 1, dtype=np.int64)
        rep[block[::-1]] = np.arange(S)[::-1]  # the first member of each block
        return ContextController.of_arrays([self.states[r] for r in rep], self.probs[rep],
                                           block[self.next[rep]], int(block[self.start]), self.order)

    @classmethod
    def of_arrays(cls, states: list, probs: np.ndarray, nxt: np.ndarray, start: int, order: int) -> ContextController:
        """The controller of these parts (``probs`` (S, |O|, |A|), ``nxt`` (S, |O| |A|))."""
        ctl = object.__new__(cls)
        ctl.states, ctl.probs, ctl.next, ctl.start, ctl.order = states, probs, nxt, int(start), order
        ctl.n_obs, ctl.n_act = probs.shape[1], probs.shape[2]
        return ctl

    def visits(self, episodes: list[np.ndarray], weights: np.ndarray | None = None) -> np.ndarray:
        """(S,): how many steps of ``episodes`` (over compact ids) are taken in each state, each
        episode counted ``weights[i]`` times (default once), all advanced together one step at a
        time."""
        out = np.zeros(len(self.states))
        lengths = np.array([len(e) for e in episodes], dtype=np.int64)
        if not lengths.sum():
            return out
        w = np.ones(len(episodes)) if weights is None else np.asarray(weights, dtype=np.float64)
        steps = np.concatenate([e for e in episodes if len(e)]).astype(np.int64)
        begin = np.concatenate([[0], np.cumsum(lengths)[:-1]])
        state = np.full(len(episodes), self.start, dtype=np.int64)
        for t in range(int(lengths.max())):
            alive = np.flatnonzero(lengths > t)
            s, rows = state[alive], begin[alive] + t
            np.add.at(out, s, w[alive])
            state[alive] = self.next[s, steps[rows, 0] * self.n_act + steps[rows, 1]]
        return out


# --------------------------------------------------------- episodes told apart by their first step

#: A first step (o, a) that at least this many episodes begin with may get a controller of its
#: own: the fewest episodes the default learner's held-out candidates ask for.
FIRST_STEP_MIN_EPISODES = 10


def first_step_codes(episodes: list[np.ndarray], n_act: int) -> np.ndarray:
    """Each episode's first step as o * |A| + a (full ids), -1 for an empty episode."""
    return np.array([int(e[0, 0]) * n_act + int(e[0, 1]) if len(e) else -1 for e in episodes], dtype=np.int64)


def first_step_machine(one: ContextController, used: np.ndarray, own: dict, rest: bool) -> ContextController:
    """The first-step split as one controller over the compact ids of ``one`` (the controller of
    all the episodes; ``used`` their full ids).

    At the reset point it predicts as ``one`` does; the first step (o, a) then takes it into
    the controller learned on the episodes that begin with that step (``own``: a fitted
    :class:`ContextPPRLearner` per first step, by its full code o * |A| + a), in the state that
    controller reaches with that step, and it stays there. A first step that begins too few
    episodes goes into ``one`` itself where ``rest`` (some episodes begin so), or else into the
    controller of the most training steps. Why: where the first step tells which task an
    episode is (a route's segment, told by its first action), contexts of a few steps do not
    remember it, and one controller mixes the tasks' policies wherever their recent steps look
    alike (docs/ppr.md, "Episodes told apart by their first step"). It is a finite-state
    controller like the others, so its PPR is exact or cut as theirs."""
    n_obs, n_act = one.n_obs, one.n_act
    full = np.append(used, -1)  # the full id of each compact id (the last: unseen)
    blocks = []  # (first step, controller, its compact id of each of one's compact ids)
    for code, learner in own.items():
        ctl = learner.controller_
        blocks.append((code, ctl, np.where(full >= 0, learner.mapping_[np.maximum(full, 0)], ctl.n_obs - 1)))
    if rest:
        blocks.append((None, one, np.arange(n_obs)))
    sizes = [len(ctl.states) for _, ctl, _ in blocks]
    offsets = np.concatenate([[1], 1 + np.cumsum(sizes)[:-1]]).astype(np.int64)
    code_of = [(ids[:, None] * n_act + np.arange(n_act)).ravel() for _, _, ids in blocks]  # one's code -> block's
    probs = np.concatenate([one.probs[[one.start]]] + [ctl.probs[:, ids] for _, ctl, ids in blocks])
    nxt = np.concatenate([np.zeros((1, n_obs * n_act), dtype=np.int64)]
                         + [off + ctl.next[:, codes] for off, (_, ctl, _), codes in zip(offsets, blocks, code_of)])
    x = np.arange(n_obs * n_act)
    full_code = np.where(full[x // n_act] >= 0, full[x // n_act] * n_act + x % n_act, -1)
    index = {code: i for i, (code, _, _) in enumerate(blocks) if code is not None}
    default = len(blocks) - 1 if rest else int(np.argmax([learner.n_steps_ for learner in own.values()]))
    target = np.array([index.get(int(c), default) for c in full_code.tolist()])
    for i, (_, ctl, _) in enumerate(blocks):
        sel = target == i
        nxt[0, sel] = offsets[i] + ctl.next[ctl.start, code_of[i][sel]]
    states = [("reset point",)] + [(code, st) for code, ctl, _ in blocks for st in ctl.states]
    order = max(ctl.order for _, ctl, _ in blocks)
    return ContextController.of_arrays(states, probs, nxt, 0, order).minimised()


class ContextPPRLearner:
    """A PPR learned through a finite-memory controller (see the module docstring).

    Parameters (stored unchanged): ``orders`` the candidate context lengths (steps), ``smoothings``
    the candidate back-off pseudo-counts, ``min_counts`` the candidate minimum number of times a
    context must occur to be kept, ``margin`` (nats) how much held-out log-likelihood a simpler
    model may lose and still be preferred, ``floor`` the share of the uniform distribution mixed
    into every prediction (no action nearly impossible), ``folds`` the cross-validation folds over episodes (fewer
    episodes than folds: leave one out; one episode: the largest order, the first smoothing),
    ``tol`` the relative residual below which a test column is dependent, ``max_core_tests`` a cap
    on the core tests (None: the exact rank, the PPR equals the controller), ``memories`` what a
    context may remember of each step (of :data:`MEMORIES`: the step (o, a), or its observation
    alone), chosen by the same cross-validation, ``first_steps`` whether the episodes that begin
    with one step may get a controller of their own (:func:`first_step_machine`, kept where the
    same folds prefer it by more than one standard error).

    Learned attributes: ``model_`` (a :class:`~learning.ppr.PPRModel`), ``controller_`` (the
    :class:`ContextController`, compact observation ids), ``memory_`` (``"steps"`` or
    ``"observations"``), ``order_``, ``smoothing_``,
    ``min_count_``, ``start_contexts_`` (whether the contexts that reach the reset point are kept
    apart), ``cv_scores_`` (held-out log-likelihood per memory (in the order of :data:`MEMORIES`,
    of those asked for), order, smoothing, minimum count and use of start contexts), ``core_tests_``, ``rank_``,
    ``n_states_`` (controller states after minimisation), ``n_steps_``, ``first_step_gain_``
    ((gain, variance) of the held-out log-likelihood of the first-step split over the one
    controller, summed over the folds; None where no two first steps begin enough episodes),
    ``first_step_classes_`` (the first steps, as full o * |A| + a, that got a controller of their
    own; empty: one controller), ``visits_`` (training steps taken in each controller state: the
    weights of a cut conversion, :meth:`to_ppr`). The choices above (order, smoothing, ...)
    are those of the one controller of all the episodes.
    """

    def __init__(self, orders=(0, 1, 2, 3, 4, 6, 8), smoothings=(0.05, 0.2, 1.0, 5.0, 25.0, 100.0),
                 min_counts=(1, 2, 3), folds: int = 5, margin: float = 2.0, floor: float = 1e-3,
                 tol: float = TOLERANCE, max_core_tests: int | None = None,
                 memories=MEMORIES, first_steps: bool = True) -> None:
        self.margin = margin
        self.first_steps = first_steps
        self.memories = memories
        self.floor = floor
        self.orders = orders
        self.smoothings = smoothings
        self.min_counts = min_counts
        self.folds = folds
        self.tol = tol
        self.max_core_tests = max_core_tests

    def _check(self) -> None:
        if not len(self.orders) or min(self.orders) < 0:
            raise UserInputError(f"orders must be a non-empty list of lengths >= 0, got {self.orders!r}")
        if not len(self.smoothings) or min(self.smoothings) <= 0:
            raise UserInputError(f"smoothings must be a non-empty list of numbers > 0, got {self.smoothings!r}")
        if not 0.0 <= self.floor < 1.0:
            raise UserInputError(f"floor must be in [0, 1), got {self.floor!r}")
        if self.folds < 2:
            raise UserInputError(f"folds must be at least 2, got {self.folds!r}")
        if not len(self.memories) or not set(self.memories) <= set(MEMORIES):
            raise UserInputError(f"memories must be a non-empty list of {', '.join(map(repr, MEMORIES))}, "
                                 f"got {self.memories!r}")

    def fit(self, data: EpisodeSet) -> ContextPPRLearner:
        """Learn the controller (:meth:`fit_controller`) and write it as a PPR: ``model_``."""
        self.fit_controller(data)
        self.model_ = self.to_ppr(data.observations, data.actions, self.max_core_tests)
        self.core_tests_ = [list(t) for t in self.model_.core_tests]
        self.rank_ = len(self.core_tests_)
        return self

    def to_ppr(self, observations, actions, max_core_tests: int | None = None) -> PPRModel:
        """The fitted controller written as a PPR over the data's vocabulary (``observations``,
        ``actions``): exact, or cut at ``max_core_tests`` (:func:`linear_to_ppr`).

        Where the cap can cut (the controller has more states than it), each state's entries
        weigh in the conversion's pivot and least squares by its training visits plus one
        (``visits_``), so that the tests left out are predicted best where the chair most often
        is (docs/ppr.md, "The context budget"); scaled so that the least visited weighs 1, the
        conversion never drops a direction the unweighted one keeps."""
        lin = self.controller_.to_linear()
        if max_core_tests is not None and len(self.controller_.states) > max_core_tests:
            w = self.visits_ + 1.0
            lin = LinearPolicy(lin.n_obs, lin.n_act, lin.x0, lin.apply_t, scale=np.sqrt(w / w.min()))
        tests, initial, m_oa, m_oaq = linear_to_ppr(lin, self.tol, max_core_tests)
        return _expand(tests, initial, m_oa, m_oaq, self.used_, self.mapping_, observations, actions)

    def _one_controller(self) -> ContextPPRLearner:
        """A learner of these parameters that learns one controller of all its episodes."""
        return ContextPPRLearner(self.orders, self.smoothings, self.min_counts, self.folds, self.margin,
                                 self.floor, self.tol, self.max_core_tests, self.memories, first_steps=False)

    def _split_by_first_step(self, data: EpisodeSet, table: ContextTable, total: np.ndarray, held: list[list[int]],
                             copies: np.ndarray) -> None:
        """Where two or more first steps each begin ``FIRST_STEP_MIN_EPISODES`` episodes, the
        controller of the first-step split (:func:`first_step_machine`) replaces the one
        controller if the folds of the cross-validation prefer it by more than one standard
        error of the per-episode differences. ``table``, ``total``, ``held`` and ``copies`` are
        the cross-validation's (its table of the chosen memory over the distinct episodes, their
        counts, each fold's distinct episodes and their copies per fold).

        Scored on the steps after the first (the split predicts the first as the one controller
        does), every controller with the one controller's choices (order, smoothing, ...): the
        split's own controllers then choose theirs by their own cross-validation, which can only
        raise what they score, so the test is on the safe side; and it counts with the one
        table, so it costs a few counts per fold where it refuses (the obstacle task's nine
        first steps)."""
        n_act = data.n_actions
        first = table.begin[:-1]  # each distinct episode's first step (no episode is empty)
        code = table.obs[first] * n_act + table.act[first]
        episodes = copies.sum(axis=1)  # each distinct episode's copies over all the folds
        per_code = np.bincount(code, weights=episodes)
        classes = np.flatnonzero(per_code >= FIRST_STEP_MIN_EPISODES)
        if len(classes) < 2:
            return
        choice = dict(orders=[self.order_], smoothings=[self.smoothing_], min_counts=[self.min_count_],
                      floor=self.floor, per_step=True)
        flag = 0 if self.start_contexts_ else 1
        lengths = np.diff(table.begin)

        def after_first(counts: np.ndarray, units: np.ndarray, weights: np.ndarray) -> np.ndarray:
            logs = table.held_out_log_likelihood(counts, units, weights, **choice)[0, 0, 0, flag]
            firsts = np.cumsum(lengths[units]) - lengths[units]
            return np.add.reduceat(logs, firsts) - logs[firsts]

        diffs, weights = [], []
        for f in range(copies.shape[1]):
            units = np.array([u for u in held[f] if per_code[code[u]] >= FIRST_STEP_MIN_EPISODES], dtype=np.int64)
            if not len(units):
                continue
            others = episodes - copies[:, f]
            one = after_first(total - table.counts(copies[:, f]), units, copies[:, f])
            own = np.zeros(len(units))
            for c in classes.tolist():
                mine = np.flatnonzero(code[units] == c)
                if len(mine):
                    own[mine] = after_first(table.counts(np.where(code == c, others, 0.0)), units[mine], copies[:, f])
            diffs.append(own - one)
            weights.append(copies[units, f])
        diffs, weights = np.concatenate(diffs), np.concatenate(weights)
        n = weights.sum()  # episodes of the classes; the others are the one controller's in both
        gain = float(weights @ diffs)
        var = float(n / (n - 1) * (weights @ (diffs - gain / n) ** 2)) if n > 1 else 0.0
        self.first_step_gain_ = (gain, var)
        if not gain > np.sqrt(var):
            return
        codes = first_step_codes(data.episodes, n_act)  # over full ids, as the subsets are cut
        full_classes = [int(self.used_[c // n_act]) * n_act + c % n_act for c in classes.tolist()]
        own = {c: self._one_controller().fit_controller(data.subset(np.flatnonzero(codes == c).tolist()))
               for c in full_classes}
        rest = bool(np.any((codes >= 0) & ~np.isin(codes, full_classes)))
        self.controller_ = first_step_machine(self.controller_, self.used_, own, rest)
        self.first_step_classes_ = sorted(own)

    def fit_controller(self, data: EpisodeSet) -> ContextPPRLearner:
        """Learn the controller only (every learned attribute but ``model_``, ``core_tests_`` and
        ``rank_``), with ``used_`` and ``mapping_`` from
        :meth:`~learning.episodes.EpisodeSet.compact_observations`."""
        check_episode_set(data)
        self._check()
        if data.n_steps == 0:
            raise UserInputError("the episodes hold no step to learn from")
        used, mapping, episodes = data.compact_observations()
        n_obs, n_act = len(used) + 1, data.n_actions
        episodes = [e for e in episodes if len(e)]
        orders, smoothings, mins = list(self.orders), list(self.smoothings), list(self.min_counts)
        memories = [m for m in MEMORIES if m in self.memories]
        flags = [True, False]
        shape = (len(memories), len(orders), len(smoothings), len(mins), len(flags))
        scores = np.zeros(shape)
        if len(episodes) >= 2:
            folds = min(self.folds, len(episodes))
            fold = np.random.default_rng(FOLD_SEED).permutation(len(episodes)) % folds
            # every context numbered once over all folds; the counts of the others are the
            # total minus the fold's own (counts are sums of ones: exact)
            distinct, held, copies = _distinct([[e for e, g in zip(episodes, fold) if g == f]
                                                for f in range(folds)])
            tables = [ContextTable(distinct, n_obs, n_act, max(orders), m == "observations") for m in memories]
            totals = [table.counts(copies.sum(axis=1)) for table in tables]
            for table, total, out in zip(tables, totals, scores):
                for f in range(folds):
                    others = total - table.counts(copies[:, f])
                    out += table.held_out_log_likelihood(others, held[f], copies[:, f], orders, smoothings,
                                                         mins, flags, self.floor)
            # The simplest model within ``margin`` nats of the best held-out score (the deeper
            # contexts often win by a fraction of a nat on small data): fewest steps of memory,
            # then (o, a) steps (observations alone only where no model of (o, a) steps with as
            # few steps is within the margin: at a tie on small data, where the chair's actions
            # are its memory, the observations alone predicted worse on pathfinding and the
            # obstacle task), then no start contexts, then the largest minimum count; the best
            # score among those.
            near = np.argwhere(scores >= scores.max() - self.margin)
            key = min((orders[k], u, flags[f], -mins[m]) for u, k, _, m, f in near)
            pick = [(scores[tuple(c)], tuple(c)) for c in near
                    if (orders[c[1]], c[0], flags[c[4]], -mins[c[3]]) == key]
            ui, ki, si, mi, fi = max(pick)[1]
            table, total = tables[ui], totals[ui]
        else:
            ui, ki, si, mi, fi = 0, int(np.argmax(orders)), 0, 0, 0
            distinct, _, copies = _distinct([episodes])
            table = ContextTable(distinct, n_obs, n_act, max(orders), memories[ui] == "observations")
            total = table.counts(copies[:, 0])
        self.cv_scores_ = scores
        self.memory_ = memories[ui]
        self.order_, self.smoothing_ = int(orders[ki]), float(smoothings[si])
        self.min_count_, self.start_contexts_ = int(mins[mi]), bool(flags[fi])
        counts = table.as_dict(total)
        ctl = ContextController(counts, self.smoothing_, self.order_, n_obs, n_act, self.min_count_,
                                self.start_contexts_, self.floor, self.memory_ == "observations").minimised()
        self.controller_ = ctl
        self.used_, self.mapping_ = used, mapping
        self.n_steps_ = data.n_steps
        self.first_step_gain_, self.first_step_classes_ = None, []
        if self.first_steps and len(episodes) >= 2:
            self._split_by_first_step(data, table, total, held, copies)
        self.n_states_ = len(self.controller_.states)
        # over the distinct episodes, each by its copies: the same counts, without a pass over
        # every one of 10^6 obstacle steps' 333,334 episodes
        self.visits_ = self.controller_.visits(distinct, copies.sum(axis=1))
        return self
