"""Finite-state controllers (FSCs) as policy models, and the ``fsc-model`` file (docs/spec.md section 4).

A K-state controller over |O| observations and |A| actions is three tables:

- ``initial``  (|O|, K): Pr(s_1 | o_1), the controller state at a reset point given the first
  observation;
- ``psi``      (K, |A|): Pr(a_i | s_i), the action the controller emits in a state;
- ``eta``      (K, |A|, |O|, K): Pr(s_{i+1} | s_i, a_i, o_{i+1}), how the controller moves once it
  has acted and perceived the next observation.

As a policy model the controller is a filter over its own (hidden) state. At the first step of an
episode the belief is ``initial[o]``; after the step (o, a) the belief is conditioned on the action,
w(s) ∝ b(s) psi[s, a], and when the next observation o' arrives it moves:
b'(s') ∝ sum_s w(s) eta[s, a, o', s']. The prediction is Pr(a | h, o) = sum_s b(s) psi[s, a].

Zero-probability cases never give an invalid distribution: an action the belief says is impossible
leaves the belief as it was (the step carries no usable information), a transition with no mass
falls back to ``initial[o']``, and a prediction with no mass is the uniform distribution.
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from typing import Any

import numpy as np

from learning.episodes import EpisodeSet
from learning.errors import UserInputError
from learning.fileio import check_header, check_names, header, nested_array, read_json
from learning.forward_backward import forward_log_likelihood
from learning.policy import PolicyModel
from learning.probability import normalise_rows

FORMAT = "fsc-model"
VERSION = 1
#: Rows of the tables must sum to 1 within this tolerance.
SUM_TOLERANCE = 1e-6


def validate_parameters(
    path: Any, n_observations: int, n_actions: int, initial: Any, psi: Any, eta: Any
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Check shapes, signs and row sums of the three tables; return them as float arrays.

    Every error is a :class:`UserInputError` naming ``path``, the table and the row at fault.
    """
    arrays = {}
    for key, value in (("initial", initial), ("psi", psi), ("eta", eta)):
        try:
            arr = np.asarray(value, dtype=np.float64)
        except (TypeError, ValueError):
            raise UserInputError(f"{path}: \"{key}\" is not a rectangular table of numbers") from None
        arrays[key] = arr
    initial, psi, eta = arrays["initial"], arrays["psi"], arrays["eta"]
    if psi.ndim != 2 or psi.shape[0] < 1:
        raise UserInputError(f"{path}: \"psi\" must be K x |A|, got shape {psi.shape}")
    k = psi.shape[0]
    expected = {
        "initial": ((n_observations, k), "|O| x K"),
        "psi": ((k, n_actions), "K x |A|"),
        "eta": ((k, n_actions, n_observations, k), "K x |A| x |O| x K"),
    }
    for key, (shape, dims) in expected.items():
        arr = arrays[key]
        if arr.shape != shape:
            raise UserInputError(
                f"{path}: \"{key}\" must be {dims} = {' x '.join(map(str, shape))} "
                f"(K = {k} states from psi), got shape {arr.shape}"
            )
        if not np.all(np.isfinite(arr)):
            bad = tuple(int(i) for i in np.argwhere(~np.isfinite(arr))[0])
            raise UserInputError(f"{path}: {key}{list(bad)} is not a finite number")
        if np.any(arr < 0):
            bad = tuple(int(i) for i in np.argwhere(arr < 0)[0])
            raise UserInputError(
                f"{path}: {key}{list(bad)} is negative ({arr[bad]:g}); probabilities must be >= 0"
            )
        sums = arr.sum(axis=-1)
        off = np.abs(sums - 1.0) > SUM_TOLERANCE
        if np.any(off):
            bad = tuple(int(i) for i in np.argwhere(off)[0])
            raise UserInputError(
                f"{path}: row {key}{list(bad)} sums to {sums[bad]:.9g}, not 1 "
                f"(tolerance {SUM_TOLERANCE:g})"
            )
    return initial, psi, eta


class FSCModel(PolicyModel):
    """A K-state finite-state controller as a policy model (see the module docstring)."""

    def __init__(self, observations, actions, initial, psi, eta) -> None:
        self.observations = list(observations)
        self.actions = list(actions)
        self.initial, self.psi, self.eta = validate_parameters(
            "<fsc-model>", len(self.observations), len(self.actions), initial, psi, eta
        )
        self.reset()

    @property
    def n_states(self) -> int:
        return int(self.psi.shape[0])

    # ----------------------------------------------------------------- the filter
    def reset(self) -> None:
        self._carry: tuple[np.ndarray, int] | None = None  # (w over s_i given a_i, a_i)
        self._cache: tuple[int, np.ndarray] | None = None  # (o, belief) of the current step

    def _check_ids(self, observation: int, action: int | None = None) -> None:
        if not 0 <= observation < self.n_observations:
            raise ValueError(f"observation id {observation} out of range 0..{self.n_observations - 1}")
        if action is not None and not 0 <= action < self.n_actions:
            raise ValueError(f"action id {action} out of range 0..{self.n_actions - 1}")

    def belief(self, observation: int) -> np.ndarray:
        """Pr(s_i | h, o_i) for the observation just perceived (non-negative, summing to 1)."""
        observation = int(observation)
        self._check_ids(observation)
        if self._cache is not None and self._cache[0] == observation:
            return self._cache[1]
        if self._carry is None:
            b = self.initial[observation]
        else:
            w, a = self._carry
            b = w @ self.eta[:, a, observation, :]
            total = b.sum()
            b = b / total if total > 0 else self.initial[observation]
        b = normalise_rows(b)
        self._cache = (observation, b)
        return b

    def predict(self, observation: int) -> np.ndarray:
        return normalise_rows(self.belief(observation) @ self.psi)

    def update(self, observation: int, action: int) -> None:
        observation, action = int(observation), int(action)
        self._check_ids(observation, action)
        b = self.belief(observation)
        w = b * self.psi[:, action]
        total = w.sum()
        self._carry = (w / total if total > 0 else b, action)
        self._cache = None

    # ------------------------------------------------------- vectorised likelihood
    def log_likelihood(self, episodes: Iterable[np.ndarray], floor: float = 1e-300) -> float:
        """Same number as :meth:`PolicyModel.log_likelihood`, by the forward pass over all the
        episodes at once; where a step's probability is at or below ``floor`` the step-by-step
        filter runs instead, so that its fallbacks apply exactly."""
        data = EpisodeSet(self.observations, self.actions, list(episodes))
        total = forward_log_likelihood(self.initial, self.psi, self.eta, data, floor)
        if total is None:
            total = PolicyModel.log_likelihood(self, data.episodes, floor)
        self.reset()
        return total

    # ------------------------------------------------------------------- the file
    def to_json(self) -> dict[str, Any]:
        return {
            **header(FORMAT, VERSION, self.observations, self.actions),
            "initial": self.initial.tolist(),
            "psi": self.psi.tolist(),
            "eta": self.eta.tolist(),
        }

    @classmethod
    def from_json(cls, obj: Any, path: str | os.PathLike = "<fsc-model>") -> FSCModel:
        check_header(path, obj, FORMAT, VERSION)
        observations = check_names(path, obj, "observations")
        actions = check_names(path, obj, "actions")
        for key in ("initial", "psi", "eta"):
            if key not in obj:
                raise UserInputError(f"{path}: \"{key}\" is missing")
        psi_raw = obj["psi"]
        if not isinstance(psi_raw, list) or not psi_raw:
            raise UserInputError(f"{path}: \"psi\" must be a non-empty K x |A| nested list")
        n_obs, n_act, k = len(observations), len(actions), len(psi_raw)
        psi = nested_array(path, psi_raw, "psi", (k, n_act), "K x |A|")
        initial = nested_array(path, obj["initial"], "initial", (n_obs, k), "|O| x K")
        eta = nested_array(path, obj["eta"], "eta", (k, n_act, n_obs, k), "K x |A| x |O| x K")
        initial, psi, eta = validate_parameters(path, n_obs, n_act, initial, psi, eta)
        return cls(observations, actions, initial, psi, eta)

    @classmethod
    def load(cls, path: str | os.PathLike) -> FSCModel:
        return cls.from_json(read_json(path, (FORMAT,)), path)


def load_fsc(path: str | os.PathLike) -> FSCModel:
    """Read and validate an ``fsc-model`` file."""
    return FSCModel.load(path)
