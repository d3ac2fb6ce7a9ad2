"""RMSD and KL of a policy model against the teacher's true distributions (docs/spec.md section 5).

A test trajectory is a list of episodes (each from a reset point) with, per step, the teacher's
true action distribution. The model is reset at the start of every episode.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from learning.policy import PolicyModel

KL_FLOOR = 1e-6


def predictions(model: PolicyModel, episodes: Sequence[np.ndarray]) -> np.ndarray:
    """The model's Pr(a | h_i, o_i) at every step, ``(L, |A|)``, episodes concatenated."""
    parts = model.predict_episodes([e for e in episodes if len(e)])
    return np.concatenate(parts) if parts else np.zeros((0, model.n_actions))


def rmsd_of(predicted: np.ndarray, true: np.ndarray) -> float:
    """sqrt( sum_i sum_a (p_hat - p)^2 / (L |A|) )."""
    return float(np.sqrt(np.mean((np.asarray(predicted) - np.asarray(true)) ** 2)))


def kl_of(predicted: np.ndarray, true: np.ndarray, floor: float = KL_FLOOR) -> float:
    """Mean over steps of sum_a p log(p / q); q floored at ``floor`` and renormalised; p = 0 terms count 0."""
    p = np.asarray(true, dtype=float)
    q = np.maximum(np.asarray(predicted, dtype=float), floor)
    q = q / q.sum(axis=1, keepdims=True)
    with np.errstate(divide="ignore", invalid="ignore"):
        terms = np.where(p > 0, p * np.log(p / q), 0.0)
    return float(terms.sum(axis=1).mean())


def quadratic_score(predicted: np.ndarray, taken: np.ndarray) -> np.ndarray:
    """The quadratic (Brier) score of each prediction for the action then taken, per row:
    ``2 p[a] - sum_b p[b]^2 - 1 = -||p - e_a||^2``, from -2 (all mass on another action) to 0.

    A proper scoring rule whose expectation over the teacher's actions is
    ``-||p - pi||^2 - (1 - ||pi||^2)``: differences between two models' mean scores estimate the
    differences of their squared errors against the teacher's distribution ``pi``, the RMSD's
    terms, from the actions alone. Bounded, unlike the log score, so a step a model calls
    impossible costs at most 2 (docs/ppr.md, "The held-out score").
    """
    p = np.asarray(predicted, dtype=np.float64)
    rows = np.arange(len(p))
    return 2.0 * p[rows, np.asarray(taken)] - (p * p).sum(axis=1) - 1.0


def evaluate(model: PolicyModel, episodes: Sequence[np.ndarray], distributions: Sequence[np.ndarray]) -> dict:
    """RMSD and KL of ``model`` along the test episodes against the true distributions."""
    predicted = predictions(model, episodes)
    true = np.concatenate([d for d, e in zip(distributions, episodes) if len(e)])
    if predicted.shape != true.shape:
        raise ValueError(f"{len(true)} true distributions for {len(predicted)} steps")
    return {"rmsd": rmsd_of(predicted, true), "kl": kl_of(predicted, true), "steps": int(len(true))}
