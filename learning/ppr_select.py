"""Model selection on a held-out fifth of the episodes (beyond the paper: the default learner's
choice of how many of Algorithm 1's core tests to keep, and whether the merged-histories machine
predicts better than the refined PPR).

A fixed pseudo-random fifth of the episodes is held out (:func:`held_out_split`); models learned
on the other four fifths are scored by the log-likelihood of the fifth's steps (eq. 5 along
eq. 4, :func:`held_out_log_probs`). :func:`select_rank` scores the first r discovered core tests
for each r and keeps the fewest within one standard error of the best
(:func:`fewest_within_one_se`); :func:`merge_candidates` scores the merged-histories machine
(learning/ppr_merge.py) at each level of ``MERGE_ALPHAS``; :func:`choose` picks the level to keep,
or None for the PPR; :func:`final_machine` relearns the chosen machine on all the episodes.
docs/ppr.md gives the reasons and the measurements.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from learning.counting import PrefixTree
from learning.episodes import EpisodeSet
from learning.policy_matrix import columns_for
from learning.ppr_merge import StateMachine, machine_to_ppr, merge_states
from learning.ppr_parameters import counting_parameters
from learning.ppr_refine import refine_from_two_starts
from learning.tree_filter import filter_states, node_log_probs

#: Seed of the fixed split of episodes used to choose the number of core tests.
VALIDATION_SEED = 0
#: Levels of the merge test tried as candidates of the merged-histories learner (the held-out
#: fifth chooses among them and the refined PPR: docs/ppr.md, "Merged histories").
MERGE_ALPHAS = (1e-2, 1e-3, 1e-4, 1e-5, 1e-6)
#: A merged machine is a candidate only if its PPR has at most this many parameters
#: (|O| |A| N^2; about 5 MB of ppr-model JSON).
MAX_MERGED_PARAMETERS = 250_000
#: Probabilities of held-out steps are floored here: an action a model calls impossible costs
#: log(1e-6), not infinity.
HELD_OUT_FLOOR = 1e-6


def held_out_split(data: EpisodeSet, depth) -> tuple[PrefixTree, PrefixTree] | None:
    """The prefix trees of the four fifths learned on and the fifth held out (None when either
    is empty). A fixed pseudo-random fifth: a rule such as every fifth episode could pick one
    segment of a route, or one phase of any periodic protocol, as the whole held-out set."""
    out = np.random.default_rng(VALIDATION_SEED).random(len(data.episodes)) < 0.2
    held = [e for e, o in zip(data.episodes, out) if o]
    rest = [e for e, o in zip(data.episodes, out) if not o]
    if not held or not rest:
        return None
    return (PrefixTree.from_episodes(EpisodeSet(data.observations, data.actions, rest), depth),
            PrefixTree.from_episodes(EpisodeSet(data.observations, data.actions, held), depth))


def held_out_log_probs(val_tree: PrefixTree, initial, m_oa, m_oaq) -> np.ndarray:
    """log Pr(a | h, o) of the step into every node of the held-out tree (eq. 5 from the states
    of eq. 4, floored at ``HELD_OUT_FLOOR``)."""
    P = filter_states(val_tree, initial, m_oa, m_oaq)
    return node_log_probs(val_tree, m_oa, P, floor=HELD_OUT_FLOOR)


def fewest_within_one_se(counts: np.ndarray, log_probs: list[np.ndarray]) -> int:
    """The number of core tests to keep: the fewest whose held-out log-likelihood is within one
    standard error of the best's (the one-standard-error rule of cross-validation). The error
    is of the summed per-step difference to the best, the steps taken as independent. A
    difference the held-out fifth cannot tell from noise does not buy a core test: an extra
    test learned from few data can extrapolate badly to histories the data hardly hold (a
    reactive teacher at 600 steps: 0.15 nats better on the fifth, 14 times the oracle's RMSD on
    a fresh stream)."""
    w = counts.astype(np.float64)
    totals = [float((w * lp).sum()) for lp in log_probs]
    best = int(np.argmax(totals))
    n = w.sum()
    for r in range(best):
        d = log_probs[best] - log_probs[r]
        mean = float((w * d).sum()) / n
        se = float(np.sqrt((w * (d - mean) ** 2).sum()))
        if totals[best] - totals[r] <= se:
            return r + 1
    return best + 1


@dataclass
class RankSelection:
    """What :func:`select_rank` found: the number of core tests to keep, the held-out
    log-likelihood per number scored, per number the refinement's iterations (0: none) and the
    held-out log-probabilities per node of each number scored."""

    keep: int
    scores: list[float]
    iterations: list[int]
    log_probs: dict[int, np.ndarray] = field(default_factory=dict)


def select_rank(split: tuple[PrefixTree, PrefixTree] | None, tests, max_history: int | None,
                refit_iterations: int, refine_iterations: int, select: bool = True,
                refine_on: bool = False) -> RankSelection:
    """How many of the discovered core tests (in their order of discovery, each test's tail
    comes before it) give the best log-likelihood of held-out episodes, and for each number
    the refinement iterations after which the held-out likelihood was best (0: none).

    Without ``select`` only the full number is scored (for the refinement's stopping point).
    """
    if split is None:
        return RankSelection(len(tests), [], [0] * len(tests))
    fit_tree, val_tree = split
    columns = columns_for(fit_tree, tests)
    scores: list[float] = []
    its = [0] * len(tests)
    log_probs: dict[int, np.ndarray] = {}
    ranks = range(1, len(tests) + 1) if select else [len(tests)]
    for r in ranks:
        # a shorter refit: ranks are compared, the final fit comes after on all the data
        initial, m_oa, m_oaq = counting_parameters(fit_tree, columns[:r], max_history, min(refit_iterations, 5))
        if refine_on and r > 1:  # rank 1: the counts are already the likelihood's maximum
            ref = refine_from_two_starts(fit_tree, columns[:r], initial, m_oaq, max_history, refine_iterations)
            initial, m_oa, m_oaq = ref.initial, ref.m_oaq[:, :, 0], ref.m_oaq
            its[r - 1] = max(ref.iterations, 1)
        lp = held_out_log_probs(val_tree, initial, m_oa, m_oaq)
        log_probs[r] = lp
        scores.append(float((val_tree.count * lp).sum()))
        if len(scores) >= 3 and scores[-1] < scores[-2] < scores[-3]:
            break  # two losses in a row: more core tests only fit noise (saves the time)
    if not select:
        return RankSelection(len(tests), scores, its, log_probs)
    keep = fewest_within_one_se(val_tree.count, [log_probs[r] for r in range(1, len(scores) + 1)])
    return RankSelection(keep, scores, its, log_probs)


@dataclass
class MergeCandidates:
    """Per level of the merge test scored: the held-out log-likelihood, the log-probabilities per
    node and the machine's number of states."""

    scores: dict[float, float] = field(default_factory=dict)
    log_probs: dict[float, np.ndarray] = field(default_factory=dict)
    sizes: dict[float, int] = field(default_factory=dict)


def merge_candidates(split: tuple[PrefixTree, PrefixTree], max_core_tests: int) -> MergeCandidates:
    """Held-out log-likelihood of the merged-histories PPR learned on the other four fifths,
    per level of the merge test in ``MERGE_ALPHAS`` (levels giving the same machine size are
    scored once; machines too large for ``max_core_tests`` or ``MAX_MERGED_PARAMETERS`` are
    left out)."""
    fit_tree, val_tree = split
    out = MergeCandidates()
    seen: set = set()
    for a in sorted(MERGE_ALPHAS):  # of equal machines the strictest level is kept
        machine = merge_states(fit_tree, a)
        key = (machine.n_states, machine.delta.tobytes())
        if key in seen:
            continue
        seen.add(key)
        K = machine.n_states
        if K == 1:
            continue  # one state is the PPR of rank 1, which the rank selection scored
        if K > max_core_tests or fit_tree.n_observations * fit_tree.n_actions * K * K > MAX_MERGED_PARAMETERS:
            continue
        _, initial, m_oa, m_oaq = machine_to_ppr(machine)
        lp = held_out_log_probs(val_tree, initial, m_oa, m_oaq)
        out.scores[a] = float((val_tree.count * lp).sum())
        out.log_probs[a] = lp
        out.sizes[a] = K
    return out


def choose(val_tree: PrefixTree, ppr_log_probs: np.ndarray | None, merged: MergeCandidates,
           rank: int) -> float | None:
    """The level of the merge test whose machine to keep, or None for the refined PPR of
    ``rank`` core tests: the candidate with the highest held-out log-likelihood (of equal
    scores, the one with the fewest free parameters: |O| |A| N^2 for the PPR,
    K |O| (|A| - 1) for a machine of K states). None also when the PPR was not scored (no rank
    selection, no refinement: no judge)."""
    if ppr_log_probs is None:
        return None
    n_obs, n_act = val_tree.n_observations, val_tree.n_actions
    cands = [(float((val_tree.count * ppr_log_probs).sum()), -n_obs * n_act * rank * rank, None)]
    for a, K in merged.sizes.items():
        lp = merged.log_probs[a]
        cands.append((float((val_tree.count * lp).sum()), -K * n_obs * (n_act - 1), a))
    return max(cands, key=lambda c: c[:2])[2]


def final_machine(tree: PrefixTree, alpha: float, n_states: int) -> StateMachine:
    """The machine of all the episodes with as many states as the held-out fifth chose: the
    number of states is what the fifth judged, and a level that splits the four fifths
    into K states can split more data into more (on a teacher whose memory is not finite
    state the machine grows with data). The level chosen when no level gives K states."""
    chosen = merge_states(tree, alpha)
    if chosen.n_states == n_states:
        return chosen
    for a in sorted(MERGE_ALPHAS):
        if a != alpha:
            m = merge_states(tree, a)
            if m.n_states == n_states:
                return m
    return chosen
