"""The linear Predictive Policy Representation (paper section 4, docs/spec.md section 4).

The state is p = Pr(Q | h), the success probabilities of the N core tests after the history h
(``p[0]`` is the empty test, always 1). Eq. 5 (:func:`eq5_predict`) and eq. 4
(:func:`eq4_update`) are written once, for a batch of states, with the clipping and the
fall-back that docs/spec.md fixes so that a learned (hence slightly wrong) model can run for ever
without producing an invalid distribution or a non-finite state. :meth:`PPRModel.predict` and
:meth:`PPRModel.update` run them on a batch of one; the learner runs them over every history of
the data at once (learning/tree_filter.py) and the refinement back-propagates through them
(learning/ppr_refine.py).
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np

from learning.errors import UserInputError
from learning.fileio import (
    check_header,
    check_names,
    check_step,
    header,
    nested_array,
    pack_array,
    read_json,
    unpack_array,
)
from learning.policy import PolicyModel

FORMAT = "ppr-model"
#: The versions read. Version 2 stores the parameters of observations that share them once
#: (docs/spec.md); a model whose observations all differ is still written as version 1. Version 3
#: is version 2 with its large arrays packed (:func:`learning.fileio.pack_array`).
VERSIONS = (1, 2, 3)
#: Writers pack an array of more numbers than this (version 3): past it nobody reads the numbers
#: by eye, and as text a number takes 4 to 24 bytes, a zero no fewer than 4, where packed zeros
#: take almost nothing (docs/spec.md).
MAX_TEXT_NUMBERS = 2**16
#: Below this the denominator Pr(o a | h) of eq. 4 counts as zero (docs/spec.md section 4).
DENOMINATOR_FLOOR = 1e-9


def eq5_predict(m_oa_rows: np.ndarray, states: np.ndarray, parts: bool = False):
    """Eq. 5: Pr(a | h, o) from the state p(h), ``(..., |A|)``, for one state or a batch.

    ``m_oa_rows`` ``(..., |A|, N)`` holds ``m_oa[o]`` of each state's observation, ``states``
    ``(..., N)`` the states p(h) (no leading axis: one state, the model's own step). The scores
    r_a = m_oa[o][a] . p are clipped at 0 (negatives and NaN, an overflow, count as 0) and
    divided by their sum; where the sum is 0 or not finite the prediction is uniform. With
    ``parts`` also the clipped scores and their sums (for a gradient through eq. 5).
    """
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):  # guarded below
        r = np.einsum("...ak,...k->...a", m_oa_rows, states)
        r = np.where(r > 0.0, r, 0.0)
        total = r.sum(axis=-1)
        probs = r / total[..., None]
    ok = (total > 0.0) & (total < np.inf)
    if not ok.all():
        probs[~ok] = 1.0 / r.shape[-1]
    return (probs, r, total) if parts else probs


#: numpy's floating-point warnings that eq. 4 guards against itself (an overflow, 0 / 0).
QUIET = {"over": "ignore", "invalid": "ignore", "divide": "ignore"}


def eq4_update(m_oaq_rows: np.ndarray, states: np.ndarray, initial: np.ndarray, parts: bool = False):
    """Eq. 4: the next state p(h o a) = M p(h) / (m_oa . p(h)), ``(..., N)``, for one state or a
    batch.

    ``m_oaq_rows`` ``(..., N, N)`` holds ``m_oaq[o, a]`` of each state's step; its row 0 is
    ``m_oa[o, a]``, so the denominator is the first entry of ``M p``. Where the denominator is
    at most ``DENOMINATOR_FLOOR`` (a step the model thinks impossible) or the quotient is not
    finite (an overflow), the state starts afresh at ``initial``; then the state is clipped to
    [0, 1] and ``p[0]`` set to 1. With ``parts`` also what a backward pass needs: whether each
    state's quotient was used, the state before clipping and the denominators.
    """
    with np.errstate(**QUIET):  # guarded in the update
        return eq4_update_quiet(m_oaq_rows, states, initial, parts)


def eq4_update_quiet(m_oaq_rows: np.ndarray, states: np.ndarray, initial: np.ndarray, parts: bool = False):
    """:func:`eq4_update` for a caller that holds ``np.errstate(**QUIET)`` around a loop of many
    small batches (entering it costs about a fifth of a small batch's update): the same
    arithmetic, the same results."""
    num = np.einsum("...ij,...j->...i", m_oaq_rows, states)
    den = num[..., 0]
    ok = den > DENOMINATOR_FLOOR
    u = num / den[..., None]
    if not ok.all():
        u[~ok] = initial
    if not np.isfinite(u).all():  # rare: one reduction tells whether to look row by row
        bad = ~np.isfinite(u).all(axis=-1)
        ok = ok & ~bad
        u[bad] = initial
    new = np.maximum(u, 0.0)  # the clipping to [0, 1] (np.clip costs more on small arrays)
    np.minimum(new, 1.0, out=new)
    new[..., 0] = 1.0
    return (new, ok, u, den) if parts else new


class PPRModel(PolicyModel):
    """A linear PPR over observation ids ``0..|O|-1`` and action ids ``0..|A|-1``.

    ``core_tests[i]`` is a list of ``(o, a)`` steps (``core_tests[0] == []``), ``initial`` is
    Pr(Q | empty history), ``m_oa`` has shape ``(|O|, |A|, N)`` and ``m_oaq`` ``(|O|, |A|, N, N)``
    with ``m_oaq[o, a, 0] == m_oa[o, a]``. The model copies the arrays, unless ``copy=False``:
    then it takes float64 arrays as they are, for a caller that made them for it (the learners'
    models of a whole route hold hundreds of MB, and each copy costs its time and its memory).
    """

    def __init__(self, observations, actions, core_tests, initial, m_oa, m_oaq, *, copy: bool = True) -> None:
        self.observations = list(observations)
        self.actions = list(actions)
        self.core_tests = [[(int(o), int(a)) for o, a in q] for q in core_tests]
        as_array = np.array if copy else np.asarray
        self.initial = np.array(initial, dtype=np.float64)
        self.m_oa = as_array(m_oa, dtype=np.float64)
        self.m_oaq = as_array(m_oaq, dtype=np.float64)
        n_obs, n_act, n = len(self.observations), len(self.actions), len(self.core_tests)
        if n == 0 or self.core_tests[0]:
            raise ValueError("core_tests[0] must be the empty test")
        if self.initial.shape != (n,):
            raise ValueError(f"initial has shape {self.initial.shape}, expected ({n},)")
        if self.m_oa.shape != (n_obs, n_act, n):
            raise ValueError(f"m_oa has shape {self.m_oa.shape}, expected {(n_obs, n_act, n)}")
        if self.m_oaq.shape != (n_obs, n_act, n, n):
            raise ValueError(f"m_oaq has shape {self.m_oaq.shape}, expected {(n_obs, n_act, n, n)}")
        if not np.array_equal(self.m_oaq[:, :, 0], self.m_oa, equal_nan=True):
            raise ValueError("m_oaq[:, :, 0] must equal m_oa (the first core test is the empty test)")
        self._p = self.initial.copy()

    # -- the filter -------------------------------------------------------------------------

    @property
    def n_core_tests(self) -> int:
        return len(self.core_tests)

    @property
    def state(self) -> np.ndarray:
        """A copy of Pr(Q | h) for the current history."""
        return self._p.copy()

    def reset(self) -> None:
        self._p = self.initial.copy()

    def predict(self, observation: int) -> np.ndarray:
        o = self._check_obs(observation)
        return eq5_predict(self.m_oa[o], self._p)

    def update(self, observation: int, action: int) -> None:
        o = self._check_obs(observation)
        if not 0 <= action < self.n_actions:
            raise ValueError(f"action id {action} is out of range 0..{self.n_actions - 1}")
        self._p = eq4_update(self.m_oaq[o, action], self._p, self.initial)

    def predict_episodes(self, episodes) -> list[np.ndarray]:
        """Predictions along each episode from a reset, all episodes at once: one batched eq. 5
        and eq. 4 per step index over the episodes still running (the same numbers as
        :meth:`predict_episode` episode by episode). The model is left at a reset."""
        eps = [np.asarray(e, dtype=np.int64).reshape(-1, 2) for e in episodes]
        lengths = np.array([len(e) for e in eps], dtype=np.int64)
        out = [np.empty((n, self.n_actions)) for n in lengths]
        self.reset()
        if not len(eps) or lengths.max() == 0:
            return out
        steps = np.concatenate(eps)
        for values, n, what in ((steps[:, 0], self.n_observations, "observation"),
                                (steps[:, 1], self.n_actions, "action")):
            bad = (values < 0) | (values >= n)
            if bad.any():
                raise ValueError(f"{what} id {int(values[bad][0])} is out of range 0..{n - 1}")
        starts = np.concatenate([[0], np.cumsum(lengths)[:-1]])
        order = np.argsort(-lengths, kind="stable")  # the episodes running at step t: a prefix
        negative = -lengths[order]  # ascending
        pred = np.empty((len(steps), self.n_actions))
        P = np.broadcast_to(self.initial, (len(eps), self.n_core_tests)).copy()
        with np.errstate(**QUIET):
            for t in range(int(lengths.max())):
                alive = int(np.searchsorted(negative, -t, side="left"))  # episodes longer than t
                rows = starts[order[:alive]] + t
                o, a = steps[rows, 0], steps[rows, 1]
                pred[rows] = eq5_predict(self.m_oa[o], P[:alive])
                P[:alive] = eq4_update_quiet(self.m_oaq[o, a], P[:alive], self.initial)
        for i, (s, n) in enumerate(zip(starts, lengths)):
            out[i][:] = pred[s: s + n]
        return out

    def _check_obs(self, observation: int) -> int:
        if not 0 <= observation < self.n_observations:
            raise ValueError(
                f"observation id {observation} is out of range 0..{self.n_observations - 1}"
            )
        return int(observation)

    # -- files ------------------------------------------------------------------------------

    def to_json(self) -> dict[str, Any]:
        """The ``ppr-model`` object: version 1, or version 2 when observations share their
        parameters (``m_oa[o]`` and ``m_oaq[o]`` equal for several o, as for the observations a
        learner never saw), each distinct block then written once with ``observation_rows[o]``
        naming o's; version 3 is version 2 with the arrays of more than ``MAX_TEXT_NUMBERS``
        numbers packed."""
        # tolist() gives Python floats, which json writes with repr precision, and a packed array
        # holds the float64 bytes: a model read back holds bit-identical arrays, hence predicts
        # exactly what this one predicts.
        rows, first = _distinct_rows(self.m_oaq)
        body = {"core_tests": [[[o, a] for o, a in q] for q in self.core_tests],
                "initial": self.initial.tolist()}
        m_oa, m_oaq = self.m_oa[first], self.m_oaq[first]
        if m_oaq.size > MAX_TEXT_NUMBERS:
            return {**header(FORMAT, 3, self.observations, self.actions), **body,
                    "observation_rows": rows.tolist(),
                    "m_oa": pack_array(m_oa) if m_oa.size > MAX_TEXT_NUMBERS else m_oa.tolist(),
                    "m_oaq": pack_array(m_oaq)}
        if len(first) == self.n_observations:
            return {**header(FORMAT, 1, self.observations, self.actions), **body,
                    "m_oa": m_oa.tolist(), "m_oaq": m_oaq.tolist()}
        return {**header(FORMAT, 2, self.observations, self.actions), **body,
                "observation_rows": rows.tolist(), "m_oa": m_oa.tolist(), "m_oaq": m_oaq.tolist()}

    @classmethod
    def load(cls, path: str | os.PathLike) -> PPRModel:
        return cls.from_json(read_json(path, (FORMAT,)), path)

    @classmethod
    def from_json(cls, obj: Any, path: str | os.PathLike = "<ppr-model>") -> PPRModel:
        """Validate a ``ppr-model`` object (version 1, 2 or 3); every error names the file and the
        faulty key."""
        version = check_header(path, obj, FORMAT, VERSIONS)
        observations = check_names(path, obj, "observations")
        actions = check_names(path, obj, "actions")
        n_obs, n_act = len(observations), len(actions)
        core_tests = _core_tests(path, obj.get("core_tests"), n_obs, n_act)
        n = len(core_tests)
        initial = _array(path, obj, "initial", (n,), "N")
        if version == 1:
            m_oa = _array(path, obj, "m_oa", (n_obs, n_act, n), "|O| x |A| x N")
            m_oaq = _array(path, obj, "m_oaq", (n_obs, n_act, n, n), "|O| x |A| x N x N")
        else:
            rows = _observation_rows(path, obj.get("observation_rows"), n_obs, version)
            n_rows = _row_count(obj.get("m_oa"), version)
            if n_rows == 0:
                packed_too = " or a packed array" if version == 3 else ""
                raise UserInputError(f"{path}: \"m_oa\" must be a non-empty R x |A| x N nested list{packed_too}")
            if n_rows <= int(rows.max()):
                raise UserInputError(f"{path}: \"observation_rows\" names row {int(rows.max())}, but \"m_oa\" "
                                     f"has {n_rows} rows")
            packed = version == 3
            m_oa = _array(path, obj, "m_oa", (n_rows, n_act, n), "R x |A| x N", packed)[rows]
            m_oaq = _array(path, obj, "m_oaq", (n_rows, n_act, n, n), "R x |A| x N x N", packed)[rows]
        if initial[0] != 1.0:
            raise UserInputError(f"{path}: \"initial\"[0] is {float(initial[0])!r}; the empty test has probability 1")
        if np.any(initial < 0.0) or np.any(initial > 1.0):
            raise UserInputError(f"{path}: \"initial\" holds a value outside [0, 1]")
        bad = np.argwhere(m_oaq[:, :, 0, :] != m_oa)
        if len(bad):
            o, a, _ = bad[0]
            where = f"[{o}][{a}]" if version == 1 else f"[{int(rows[o])}][{a}]"
            raise UserInputError(
                f"{path}: \"m_oaq\"{where}[0] differs from \"m_oa\"{where} (they are the same test)"
            )
        return cls(observations, actions, core_tests, initial, m_oa, m_oaq)


def _distinct_rows(m_oaq: np.ndarray) -> tuple[np.ndarray, list[int]]:
    """``rows[o]``, the index of o's block among the distinct blocks ``m_oaq[o]`` (bit for bit),
    and the first observation of each distinct block, in order of first appearance."""
    index: dict[bytes, int] = {}
    first: list[int] = []
    rows = np.empty(len(m_oaq), dtype=np.int64)
    for o in range(len(m_oaq)):
        key = m_oaq[o].tobytes()
        if key not in index:
            index[key] = len(first)
            first.append(o)
        rows[o] = index[key]
    return rows, first


def _observation_rows(path, raw: Any, n_obs: int, version: int) -> np.ndarray:
    if not isinstance(raw, list) or len(raw) != n_obs:
        got = f"a list of {len(raw)}" if isinstance(raw, list) else repr(type(raw).__name__)
        raise UserInputError(f"{path}: a ppr-model of version {version} needs \"observation_rows\", a list of "
                             f"{n_obs} row numbers (one per observation), got {got}")
    for o, r in enumerate(raw):
        if type(r) is not int or r < 0:
            raise UserInputError(f"{path}: \"observation_rows\"[{o}] must be a row number (0, 1, ...), got {r!r}")
    return np.asarray(raw, dtype=np.int64)


def _core_tests(path, raw: Any, n_obs: int, n_act: int) -> list[list[tuple[int, int]]]:
    if not isinstance(raw, list) or not raw:
        raise UserInputError(f"{path}: \"core_tests\" must be a non-empty list of tests")
    tests = []
    for i, test in enumerate(raw):
        if not isinstance(test, list):
            raise UserInputError(f"{path}: core test {i} is not a list of [observation, action] steps")
        steps = []
        for j, step in enumerate(test):
            steps.append(check_step(path, f"core test {i}, step {j}", step, n_obs, n_act))
        tests.append(steps)
    if tests[0]:
        raise UserInputError(f"{path}: core test 0 must be the empty test []")
    if any(not t for t in tests[1:]):
        raise UserInputError(f"{path}: only core test 0 may be the empty test")
    if len({tuple(t) for t in tests}) != len(tests):
        raise UserInputError(f"{path}: \"core_tests\" has repeated tests")
    return tests


def _row_count(raw: Any, version: int) -> int:
    """The rows of ``m_oa`` in a version-2 or version-3 file, as it holds them (0 if neither a
    list nor, in version 3, a packed array with a shape)."""
    if isinstance(raw, list):
        return len(raw)
    if version == 3 and isinstance(raw, dict) and isinstance(raw.get("shape"), list) and raw["shape"]:
        first = raw["shape"][0]
        return first if type(first) is int and first > 0 else 0
    return 0


def _array(path, obj: dict, key: str, shape: tuple[int, ...], dims: str, packed: bool = False) -> np.ndarray:
    """A nested list of finite numbers of exactly ``shape`` (no ragged lists, no NaN) or, where
    ``packed`` (version 3), a packed array of that shape."""
    raw = obj.get(key)
    if raw is None:
        raise UserInputError(f"{path}: \"{key}\" is missing")
    if packed and isinstance(raw, dict):
        return unpack_array(path, raw, key, shape, dims)
    return nested_array(path, raw, key, shape, dims)
