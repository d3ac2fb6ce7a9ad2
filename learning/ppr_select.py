"""Model selection on a held-out fifth of the episodes (beyond the paper: the default learner's
choice of how many of Algorithm 1's core tests to keep, and whether the merged-histories machine
predicts better than the refined PPR).

A fixed pseudo-random fifth of the episodes is held out (:func:`held_out_split`); models learned
on the other four fifths are scored by the quadratic score of their predictions for the fifth's
steps (eq. 5 along eq. 4, :func:`held_out_scores`; it estimates the squared error against the
teacher, which the log score, dominated by a few steps a model calls impossible, did not). :func:`select_rank` scores the first r discovered core tests
for each r and keeps the best; where a smaller r is within one standard error of it
(:func:`fewest_within_one_se`) the fifth cannot tell, and five folds decide
(:func:`other_folds`); :func:`merge_candidates` scores the merged-histories machine
(learning/ppr_merge.py) at each level of ``MERGE_ALPHAS``; :func:`choose` picks the level to keep,
or None for the PPR; :func:`final_machine` relearns the chosen machine on all the episodes;
:class:`ContextCandidate` scores the context controller of :mod:`learning.ppr_variants` against
that choice, kept only beyond one standard error.
docs/ppr.md gives the reasons and the measurements.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from learning.baum_welch import ModeControllerEM
from learning.counting import PrefixTree
from learning.episodes import EpisodeSet
from learning.policy_matrix import columns_for
from learning.ppr import PPRModel
from learning.ppr_merge import (
    StateMachine,
    grown_machines,
    machine_log_likelihood,
    machine_of_modes,
    machine_to_ppr,
    merge_states,
    refine_transitions,
)
from learning.ppr_parameters import counting_parameters
from learning.ppr_refine import ABANDON_RATIO, refine_from_two_starts
from learning.ppr_variants import ContextPPRLearner, modes_to_ppr
from learning.tree_filter import filter_states, node_scores

#: Seed of the fixed split of episodes used to choose the number of core tests.
VALIDATION_SEED = 0
#: Levels of the merge test tried as candidates of the merged-histories learner (the held-out
#: fifth chooses among them and the refined PPR: docs/ppr.md, "Merged histories").
MERGE_ALPHAS = (1e-2, 1e-3, 1e-4, 1e-5, 1e-6)
#: A merged machine is a candidate only if its PPR has at most this many parameters
#: (|O| |A| N^2; about 5 MB of ppr-model JSON).
MAX_MERGED_PARAMETERS = 250_000
#: The context controller's PPR (:class:`ContextCandidate`) is cut to the core tests that keep
#: its stored parameters (observation blocks written, docs/spec.md, times |A| N^2) within this.
#: Where the groups keep the context controller, a model's nonzero numbers are at most these (an
#: observation's rows are nonzero only in its own group's block, the others' are zeros), so its
#: file keeps within the 20 MB a model file may take even where no number compresses: 8 bytes
#: each as packed base64 text is 10.7 bytes, 15.3 MB (version 3, docs/spec.md; 9.5 to 13.1 MB
#: packed on the whole route at 40 repetitions). Groups of episodes learned apart share
#: it in proportion to their steps, the smallest first, each passing on what it does not use, so
#: the whole model keeps to it (docs/ppr.md, "The context budget").
MAX_CONTEXT_PARAMETERS = 1_500_000
#: Where discovery proposes one core test, the context controller must beat the per-observation
#: counts by this many standard errors of the per-step difference summed over five folds (a
#: one-sided level of about 0.1%; :class:`ContextCandidate`). On 256 reactive training sets the
#: largest seen was 2.75; on teachers with memory it was 2.2 to 10 (docs/ppr.md).
ONE_TEST_MARGIN = 3.0


def silent(stage: str) -> None:
    """The progress callable of a fit that nobody watches (``PPRLearner.fit(data, progress)``)."""
#: The EM candidate (:func:`em_controller`): the mode controller of :mod:`learning.baum_welch`
#: (in mode s, perceiving o, a ~ pi[s, o] and s' ~ T[s, o, a]), learned by EM. It is the smallest
#: controller that can carry a hidden mode beside the current observation, what a mode that
#: switches at random needs and a merged machine (deterministic in the history) cannot give.
#: Written as an FSC it has its number of modes times the observations seen states. Its number of
#: modes is chosen on the fixed fifth (:class:`EMCandidate`): from 2 up, while one more mode
#: predicts the fifth better, up to this many. A candidate where discovery proposes one core test
#: (:func:`em_over_counts`) and where it proposes more (:func:`em_beats_choice`). Its random
#: starts, iteration cap and seed are below.
EM_MAX_MODES = 6
#: ... and it is tried only up to this many FSC states (six observations seen at two modes): on a
#: route segment (about ten observations seen, 20 to 22 states) the candidate of two modes took 4
#: s of a 5 s fit, where it was refused (docs/ppr.md), when EM ran over all the FSC's states.
EM_MAX_STATES = 12
#: ... and only where EM's work (:func:`em_work`), the steps of the distinct episodes (EM counts a
#: repeated episode once) times (modes + 2) squared, is at most this: about a second an EM fit of
#: 100 iterations on this project's 2-core machine (``scripts/em_work_cap.py``). EM runs over the
#: modes (:func:`learning.forward_backward.mode_forward_backward`): a step costs the passes' fixed
#: work, about that of two modes more, plus the modes squared. So 10,000 steps of 8-step episodes
#: allow six modes (640,000), 30,000 three (750,000); the obstacle protocol's 3-step episodes
#: repeat, and 10^6 of their steps are about 1,100 distinct ones.
EM_MAX_WORK = 1_000_000
EM_RESTARTS = 3
EM_MAX_ITER = 100
#: EM stops when an iteration gains less than this log-likelihood per step (the baseline's default
#: is 1e-7; the iteration cap bounds the cost on reactive data, where EM creeps on and the
#: candidate is refused). At 1e-4 the mode controller stopped short on slow random switches at
#: 10,000 steps (RMSD 0.0223 against 0.0204 at 1e-5 and 0.0191 run to 1e-7; docs/ppr.md, "The
#: mode controller").
EM_TOL = 1e-5
EM_SEED = 0
#: Pseudo-count added to every count of the mode controller's M-step (a tenth of a step): it keeps
#: every probability positive without the prior deciding the comparison with the counts, which are
#: unsmoothed. With the baseline's 1.0 the candidate won five folds by 3.2 standard errors on a
#: reactive teacher's 60 steps (Figure 5, one training set of 80 at 60 and 120 steps), by its
#: prior: it shrinks tiny counts better than the counts do. With 0.1 and with 0 none of the 80.
EM_SMOOTHING = 0.1
#: The EM candidate also starts from the machine of merged histories where a merge level gives
#: one of as many states as it has modes (:class:`ModesFromMachine`); the machine's deterministic moves,
#: first state and action frequencies are mixed with uniform ones by this much, so that EM can
#: move every probability (a zero stays zero under EM).
MACHINE_START_SOFTENING = 0.05


def context_core_tests(data: EpisodeSet, budget: int | None = None) -> int:
    """The cap on the context controller's core tests for ``budget`` stored parameters (None:
    ``MAX_CONTEXT_PARAMETERS``): the observation blocks a version-2 ``ppr-model`` writes are one
    per observation the data show and one shared by all those they never show."""
    budget = MAX_CONTEXT_PARAMETERS if budget is None else budget
    return max(1, int(np.sqrt(budget / (_observation_blocks(data) * len(data.actions)))))


def context_parameters(data: EpisodeSet, n_core_tests: int) -> int:
    """The stored parameters :func:`context_core_tests` counts for a PPR of ``n_core_tests``
    learned on ``data``: its inverse, what a group of episodes takes of the context budget."""
    return _observation_blocks(data) * len(data.actions) * n_core_tests ** 2


def _observation_blocks(data: EpisodeSet) -> int:
    seen = len(np.unique(data.steps()[:, 0]))
    return seen + (seen < len(data.observations))


def four_fifths(data: EpisodeSet) -> EpisodeSet:
    """The episodes learned on when the fixed fifth is held out (:func:`held_out_split`)."""
    return data.subset(np.flatnonzero(_folds(len(data.episodes)) != 0))


def _folds(n_episodes: int) -> np.ndarray:
    """Fold 0 to 4 of each episode: fold 0 is the fixed pseudo-random fifth (a rule such as every
    fifth episode could pick one segment of a route, or one phase of any periodic protocol, as
    the whole held-out set), the others drawn into folds 1 to 4."""
    held = np.random.default_rng(VALIDATION_SEED).random(n_episodes) < 0.2
    rest = np.random.default_rng(VALIDATION_SEED + 1).integers(1, 5, n_episodes)
    return np.where(held, 0, rest)


def _fold_sets(data: EpisodeSet, fold: np.ndarray, k: int) -> tuple[EpisodeSet, EpisodeSet] | None:
    """(the other folds, fold ``k``) as episode sets; None when either is empty."""
    held, rest = np.flatnonzero(fold == k), np.flatnonzero(fold != k)
    if not len(held) or not len(rest):
        return None
    return data.subset(rest), data.subset(held)


def _fold_split(data: EpisodeSet, depth, fold: np.ndarray, k: int) -> tuple[PrefixTree, PrefixTree] | None:
    sets = _fold_sets(data, fold, k)
    if sets is None:
        return None
    return PrefixTree.from_episodes(sets[0], depth), PrefixTree.from_episodes(sets[1], depth)


def held_out_split(data: EpisodeSet, depth) -> tuple[PrefixTree, PrefixTree] | None:
    """The prefix trees of the four fifths learned on and the fixed fifth held out (fold 0 of
    five; None when either is empty)."""
    return _fold_split(data, depth, _folds(len(data.episodes)), 0)


def other_fold_sets(data: EpisodeSet):
    """The (learned on, held out) episode sets of folds 1 to 4, empty ones skipped."""
    fold = _folds(len(data.episodes))
    for k in range(1, 5):
        sets = _fold_sets(data, fold, k)
        if sets is not None:
            yield sets


def fold_splits(data: EpisodeSet, depth):
    """Per fold 1 to 4, empty ones skipped: the episodes learned on and the (learned on, held
    out) prefix trees of depth ``depth``."""
    for fit, held in other_fold_sets(data):
        yield fit, (PrefixTree.from_episodes(fit, depth), PrefixTree.from_episodes(held, depth))


def other_folds(data: EpisodeSet, depth):
    """The (learned on, held out) trees of folds 1 to 4, empty ones skipped: with the fixed
    fifth, five-fold cross-validation."""
    for _fit, split in fold_splits(data, depth):
        yield split


def held_out_scores(val_tree: PrefixTree, initial, m_oa, m_oaq) -> np.ndarray:
    """The held-out score of the step into every node of the held-out tree: the quadratic score
    (:func:`learning.metrics.quadratic_score`) of eq. 5's prediction from the states of eq. 4
    for the action taken. Every choice of the learner sums these, weighted by the node counts."""
    P = filter_states(val_tree, initial, m_oa, m_oaq)
    return node_scores(val_tree, m_oa, P)


def _gain(counts: np.ndarray, node_scores: np.ndarray, base: np.ndarray) -> tuple[float, float]:
    """The held-out score of ``node_scores`` minus ``base``'s (per node, weighted by the node
    counts) and the variance of that sum, the steps taken as independent."""
    w = counts.astype(np.float64)
    d = node_scores - base
    total = float((w * d).sum())
    return total, float((w * (d - total / w.sum()) ** 2).sum())


def within_one_se(counts: np.ndarray, best: np.ndarray, other: np.ndarray) -> bool:
    """Whether the held-out score of ``other`` (per node, :func:`held_out_scores`) is
    within one standard error of ``best``'s: the error of the summed per-step difference, the
    steps taken as independent."""
    total, var = _gain(counts, best, other)
    return total <= float(np.sqrt(var))


def fold_totals(folds: list[tuple[np.ndarray, list[np.ndarray]]]) -> list[float]:
    """Per number of core tests (1, 2, ...), its held-out score summed over ``folds`` (node
    counts and held-out scores per node, as :func:`fewest_within_one_se` takes them)."""
    return [sum(float((counts.astype(np.float64) * scores[r]).sum()) for counts, scores in folds)
            for r in range(len(folds[0][1]))]


def fewest_within_one_se(folds: list[tuple[np.ndarray, list[np.ndarray]]]) -> int:
    """The fewest core tests whose held-out score is within one standard error of the best's
    (the one-standard-error rule of cross-validation). ``folds``: per held-out fold, its node
    counts and the held-out scores per node of each number of core tests (1, 2, ...); one fold
    is the fixed fifth (below its best the fifth cannot tell the two numbers apart, see
    :func:`select_rank`), five are :func:`ranks_over_folds`', whose sums and variances add."""
    best = int(np.argmax(fold_totals(folds)))
    for r in range(best):
        total = var = 0.0
        for counts, scores in folds:
            g, v = _gain(counts, scores[best], scores[r])
            total, var = total + g, var + v
        if total <= np.sqrt(var):
            return r + 1
    return best + 1


@dataclass
class RankSelection:
    """What :func:`select_rank` found: the number of core tests to keep, the held-out score per
    number scored, per number the refinement's iterations (0: none), the held-out scores per
    node of each number scored and, when the fifth could not tell, the scores summed over five
    folds."""

    keep: int
    scores: list[float]
    iterations: list[int]
    node_scores: dict[int, np.ndarray] = field(default_factory=dict)
    cross_validation_scores: list[float] = field(default_factory=list)
    undecided: bool = False  # the fifth could not tell and the five folds are still to run (ranks_over_folds)
    models: dict[int, tuple] = field(default_factory=dict)  # per number scored, the four fifths' (initial, m_oaq)


def _rank_candidate(fit_tree: PrefixTree, columns, r: int, max_history, refit_iterations: int,
                    refine_iterations: int, refine_on: bool, abandon_above: float | None = None):
    """(initial, m_oa, m_oaq, refinement iterations, the refinement's training log-likelihood or
    None) of the PPR of the first r core tests learned on ``fit_tree``, refined when
    ``refine_on`` (rank 1: the counts are already the likelihood's maximum). A shorter refit:
    ranks are compared, the final fit comes after on all the data. None where the refinement is
    abandoned above ``abandon_above`` (:func:`select_rank`)."""
    initial, m_oa, m_oaq = counting_parameters(fit_tree, columns[:r], max_history, min(refit_iterations, 5))
    if refine_on and r > 1:
        ref = refine_from_two_starts(fit_tree, columns[:r], initial, m_oaq, max_history, refine_iterations,
                                     abandon_above)
        if ref is None:
            return None
        return ref.initial, ref.m_oaq[:, :, 0], ref.m_oaq, max(ref.iterations, 1), ref.train_ll
    return initial, m_oa, m_oaq, 0, None


def select_rank(split: tuple[PrefixTree, PrefixTree] | None, tests, max_history: int | None,
                refit_iterations: int, refine_iterations: int, select: bool = True,
                refine_on: bool = False, data: EpisodeSet | None = None, depth=None,
                cross_validate: bool = True, progress: Callable[[str], None] = silent) -> RankSelection:
    """How many of the discovered core tests (in their order of discovery, each test's tail
    comes before it) give the best score on held-out episodes, and for each number the
    refinement's iterations (0: none).

    The fixed fifth decides unless another number it scored, fewer core tests or more, is within
    one standard error of its best: then, given the episodes ``data``, the other four folds are
    held out in turn and the sum over the five decides by :func:`fewest_within_one_se` (with the
    log score: a 600-step reactive stream +0.15 nats on the fifth for a spurious second core
    test, -32 over five folds; a 1000-step flip teacher +5.7 on the fifth, standard error 18,
    for a real one, +96 over five folds; with the quadratic score, a 1000-step
    grid-observation-flip set -4.9 on the fifth, standard error 5.5, for a real second test,
    +20.7 over five folds; docs/ppr.md). The numbers are scored in turn until two in a row are below the best,
    or until the refinement of 3 or more core tests is far behind those of fewer
    (``learning.ppr_refine.ABANDON_RATIO``).
    Without ``select`` only the full number is scored (for the refinement's stopping point).
    Without ``cross_validate`` the folds are left to the caller: ``undecided`` says they are
    due, :func:`ranks_over_folds` runs them (the learner skips them where the context controller
    wins whatever they decide). ``progress`` is told each number as it is scored.
    """
    if split is None:
        return RankSelection(len(tests), [], [0] * len(tests))
    fit_tree, val_tree = split
    columns = columns_for(fit_tree, tests)
    scores: list[float] = []
    its = [0] * len(tests)
    node_scores: dict[int, np.ndarray] = {}
    models: dict[int, tuple] = {}
    ranks = range(1, len(tests) + 1) if select else [len(tests)]
    refined_lls: list[float] = []  # the training log-likelihood of each refined number scored
    for r in ranks:
        progress(f"{'refining' if refine_on and r > 1 else 'fitting'} {r} core test{'s' if r > 1 else ''} "
                 f"(of {len(tests)} proposed)")
        # From 3 core tests on, a refinement still above ABANDON_RATIO times the smallest loss of
        # the refined models of fewer after ABANDON_AFTER iterations ends the scan: r core tests
        # can express any model of fewer, so that start is far from what the data allow; on the
        # memory bench's sets no scan met it (docs/ppr.md, "The rank scan's screen")
        bound = ABANDON_RATIO * -max(refined_lls) if (select and refine_on and refined_lls) else None
        candidate = _rank_candidate(fit_tree, columns, r, max_history, refit_iterations, refine_iterations,
                                    refine_on, bound)
        if candidate is None:
            progress(f"{r} core tests abandoned: far behind fewer")
            break
        initial, m_oa, m_oaq, its[r - 1], ll = candidate
        if ll is not None:
            refined_lls.append(ll)
        lp = held_out_scores(val_tree, initial, m_oa, m_oaq)
        node_scores[r] = lp
        models[r] = (initial, m_oaq)
        scores.append(float((val_tree.count * lp).sum()))
        if len(scores) >= 3 and max(scores[-2:]) < max(scores[:-2]):
            break  # two numbers in a row below the best: more core tests only fit noise (saves the time)
    if not select:
        return RankSelection(len(tests), scores, its, node_scores, models=models)
    keep = int(np.argmax(scores)) + 1
    # the fifth cannot tell where another number scored is within one standard error of the best,
    # fewer core tests or more: five folds, five times its episodes, decide (docs/ppr.md)
    undecided = data is not None and any(within_one_se(val_tree.count, node_scores[keep], node_scores[r])
                                         for r in node_scores if r != keep)
    selection = RankSelection(keep, scores, its, node_scores, [], undecided, models=models)
    if undecided and cross_validate:
        selection = ranks_over_folds(selection, val_tree, data, depth, tests, max_history, refit_iterations,
                                     refine_iterations, refine_on)
    return selection


def ranks_over_folds(selection: RankSelection, val_tree: PrefixTree, data: EpisodeSet, depth, tests,
                     max_history: int | None, refit_iterations: int, refine_iterations: int,
                     refine_on: bool) -> RankSelection:
    """Where the fifth could not tell (``selection.undecided``): the numbers of core tests it
    scored, learned and scored on the other four folds too. The sum over the five decides, by
    the one-standard-error rule again: the fewest core tests whose five-fold score is within one
    standard error of the best's (the per-step differences of the five held-out fifths). A
    spurious test can win five small folds by chance as it won the fifth (a reactive obstacle
    stream of 600 steps: +2.2 over five folds, one standard error 7, for a second test with 7
    times the counts' RMSD; docs/ppr.md)."""
    n = len(selection.scores)
    per_fold = [(val_tree.count, [selection.node_scores[r] for r in range(1, n + 1)])]  # scored already
    for fit_k, val_k in other_folds(data, depth):
        columns_k = columns_for(fit_k, tests)
        scores_k = []
        for r in range(1, n + 1):
            initial, m_oa, m_oaq, _, _ = _rank_candidate(fit_k, columns_k, r, max_history, refit_iterations,
                                                         refine_iterations, refine_on)
            scores_k.append(held_out_scores(val_k, initial, m_oa, m_oaq))
        per_fold.append((val_k.count, scores_k))
    return replace(selection, keep=fewest_within_one_se(per_fold), cross_validation_scores=fold_totals(per_fold),
                   undecided=False)


@dataclass(frozen=True)
class ModesMachine:
    """The key of the machine candidate made from the mode controller of ``n_modes`` modes
    (:func:`learning.ppr_merge.machine_of_modes`), beside the merge levels (floats) that key the
    merged machines in :class:`MergeCandidates`."""

    n_modes: int

    def learn(self, fit: EpisodeSet, tree: PrefixTree) -> StateMachine:
        """The machine learned on the episodes ``fit`` (EM) and their prefix tree ``tree`` (its
        transitions refined, its actions counted; the most likely of EM's runs and the machine
        grown by splitting states, :func:`_machine_of_runs`)."""
        learner, used = _mode_fit(fit, self.n_modes)
        return _machine_of_runs(learner, used, tree)


def machine_of(key, fit: EpisodeSet, tree: PrefixTree) -> StateMachine:
    """The machine of candidate ``key`` learned on ``fit`` (the episodes of ``tree``): merged at
    that level, or made from the mode controller (:class:`ModesMachine`)."""
    return key.learn(fit, tree) if isinstance(key, ModesMachine) else merge_states(tree, key)


@dataclass
class MergeCandidates:
    """Per machine candidate scored (a level of the merge test, or a :class:`ModesMachine`): the
    held-out score, the scores per node and the machine's number of states."""

    scores: dict = field(default_factory=dict)
    node_scores: dict = field(default_factory=dict)
    sizes: dict = field(default_factory=dict)

    def add(self, key, machine: StateMachine, val_tree: PrefixTree) -> None:
        """Score ``machine`` on the fifth ``val_tree`` under ``key``."""
        _, initial, m_oa, m_oaq = machine_to_ppr(machine)
        lp = held_out_scores(val_tree, initial, m_oa, m_oaq)
        self.scores[key] = float((val_tree.count * lp).sum())
        self.node_scores[key] = lp
        self.sizes[key] = machine.n_states


def merge_candidates(split: tuple[PrefixTree, PrefixTree], max_core_tests: int) -> MergeCandidates:
    """Held-out score of the merged-histories PPR learned on the other four fifths,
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
        out.add(a, machine, val_tree)
    return out


def free_parameters(n_obs: int, n_act: int, ppr_rank: int | None = None, machine_states: int | None = None,
                     modes: int | None = None) -> int:
    """What :func:`choose` counts as a candidate's free parameters: |O| |A| N^2 for the PPR of N
    core tests, K |O| (|A| - 1) for a machine of K states, and for the mode controller of M modes
    its action distributions, mode transitions and first mode, M |O| (|A| - 1) + M |O| |A| (M - 1)
    + M - 1."""
    if machine_states is not None:
        return machine_states * n_obs * (n_act - 1)
    if modes is not None:
        return modes * n_obs * (n_act - 1) + modes * n_obs * n_act * (modes - 1) + modes - 1
    return n_obs * n_act * ppr_rank * ppr_rank


def choose(val_tree: PrefixTree, ppr_scores: np.ndarray | None, merged: MergeCandidates,
           rank: int) -> float | None:
    """The level of the merge test whose machine to keep, or None for the refined PPR of
    ``rank`` core tests: of the candidates whose held-out score is within one standard error of
    the best's (:func:`within_one_se`), the one with the fewest free parameters (|O| |A| N^2 for
    the PPR, K |O| (|A| - 1) for a machine of K states), as the number of core tests is chosen.
    The fifth cannot tell them apart, and the simpler is the one to keep: on observation-flip at
    10,000 steps the refined PPR of two core tests won the fifth by 0.4 over the machine of two
    states and predicts at twice its RMSD (docs/ppr.md, "The held-out score"). None also when
    the PPR was not scored (no rank selection, no refinement: no judge)."""
    if ppr_scores is None:
        return None
    n_obs, n_act = val_tree.n_observations, val_tree.n_actions
    cands = [(float((val_tree.count * ppr_scores).sum()), -free_parameters(n_obs, n_act, ppr_rank=rank), None,
              ppr_scores)]
    for a, K in merged.sizes.items():
        lp = merged.node_scores[a]
        cands.append((float((val_tree.count * lp).sum()), -free_parameters(n_obs, n_act, machine_states=K), a, lp))
    best = max(cands, key=lambda c: c[:2])
    close = [c for c in cands if c is best or within_one_se(val_tree.count, best[3], c[3])]
    return max(close, key=lambda c: (c[1], c[0]))[2]


def _controller(fit: EpisodeSet, val_tree: PrefixTree):
    """The context controller learned on ``fit`` and its held-out scores per node."""
    learner = ContextPPRLearner().fit_controller(fit)
    return learner, learner.controller_.node_scores(val_tree, learner.mapping_)


def machine_scores(fit: EpisodeSet, split: tuple[PrefixTree, PrefixTree], key) -> np.ndarray:
    """The held-out scores per node of the machine of candidate ``key`` (:func:`machine_of`)
    learned on the split's four fifths (the episodes ``fit``), as the candidates were learned."""
    _, initial, m_oa, m_oaq = machine_to_ppr(machine_of(key, fit, split[0]))
    return held_out_scores(split[1], initial, m_oa, m_oaq)


def machines_over_folds(data: EpisodeSet, depth, val_tree: PrefixTree, fifth_scores: list[np.ndarray],
                        keys: list) -> list[tuple[np.ndarray, list[np.ndarray]]]:
    """Five folds of the machine candidates ``keys``, as :func:`fewest_within_one_se` and
    :func:`fold_totals` take them: the fixed fifth ``val_tree`` with the candidates' scores per
    node there (``fifth_scores``), then folds 1 to 4, each candidate learned on a fold's four
    fifths (:func:`machine_scores`)."""
    folds = [(val_tree.count, list(fifth_scores))]
    for fit, split in fold_splits(data, depth):
        folds.append((split[1].count, [machine_scores(fit, split, k) for k in keys]))
    return folds


class OtherFolds:
    """Folds 1 to 4 beside the fixed fifth, for judging candidates against one baseline model
    over five folds: each fold's episodes learned on, its (learned on, held out) trees and the
    baseline's held-out scores per node (``base(fit, split)``, learned on the fold's four
    fifths), built on first use and shared by the candidates judged against that baseline. Where
    discovery proposes one core test the baseline is the counts (:func:`one_test_scores`) and
    the candidates the machines and the context controller; where the fifth cannot tell the
    controller from a machine, the baseline is the machine (:func:`beats_machine_over_folds`);
    where the EM candidate is judged against several core tests, the choice among the others
    (:func:`em_beats_choice`)."""

    def __init__(self, data: EpisodeSet, depth, base) -> None:
        self.data, self.depth, self.base = data, depth, base
        self._splits: list | None = None

    def splits(self) -> list:
        """Per fold 1 to 4: (episodes learned on, (learned on, held out) trees, baseline's scores per node)."""
        if self._splits is None:
            self._splits = [(fit, split, self.base(fit, split)) for fit, split in fold_splits(self.data, self.depth)]
        return self._splits

    def gain(self, first: tuple[float, float], node_scores_of) -> tuple[float, float]:
        """A candidate's held-out gain over the baseline and its variance (:func:`_gain`) summed
        over five folds: ``first`` is the fixed fifth's; ``node_scores_of(fit, split)`` gives the
        candidate's held-out scores per node learned on a fold's four fifths."""
        total, var = first
        for fit, split, base in self.splits():
            g, v = _gain(split[1].count, node_scores_of(fit, split), base)
            total, var = total + g, var + v
        return total, var


def one_test_folds(data: EpisodeSet, depth, tests, max_history, refit_iterations: int) -> OtherFolds:
    """The five folds where discovery proposes one core test: the counts, the PPR of that test,
    are the baseline the machines and the context controller must beat."""
    return OtherFolds(data, depth, lambda fit, split: one_test_scores(split, tests, max_history, refit_iterations))


def controller_fold_scores(fit: EpisodeSet, split: tuple[PrefixTree, PrefixTree]) -> np.ndarray:
    """The context controller's held-out scores per node, learned on ``fit``."""
    return _controller(fit, split[1])[1]


def _confirmed(gain: tuple[float, float]) -> bool:
    """Whether a held-out gain (over the counts summed over five folds, or of one machine over
    another on the fifth, :meth:`EMCandidate.modes_over_folds`) is beyond ``ONE_TEST_MARGIN``
    standard errors."""
    total, var = gain
    return bool(total > ONE_TEST_MARGIN * np.sqrt(var))


def _kept_by_one_se_rule(gain: tuple[float, float], simpler: bool) -> bool:
    """:func:`choose`'s rule on a candidate's gain over the choice summed over five folds: kept
    where it is ahead by more than one standard error, or, the simpler model, where it is not
    behind by more than one."""
    total, var = gain
    return bool(total > np.sqrt(var) or (simpler and total >= -np.sqrt(var)))


def machine_over_counts(val_tree: PrefixTree, counts_scores: np.ndarray, merged: MergeCandidates,
                        folds: OtherFolds) -> tuple[float | None, float]:
    """Where discovery proposes one core test: the merge level whose machine beats the counts by
    more than ``ONE_TEST_MARGIN`` standard errors over five folds (the rule the context
    controller meets there), of those the one with the largest five-fold gain, and that gain;
    ``(None, -inf)`` when none does. The fixed fifth screens first (a higher score than the
    counts'), so on a reactive teacher about half the levels are never learned on the folds.

    Why the machines are candidates here too: a teacher whose memory is a few states that the
    observations seldom show (E -> F, the 2-phase corner teacher) can make discovery propose one
    core test on little data while the merged machine of 2 states already predicts better than
    the context controller (docs/ppr.md, "Machines where one core test is proposed")."""
    best, best_gain = None, -np.inf
    for alpha in merged.sizes:
        first = _gain(val_tree.count, merged.node_scores[alpha], counts_scores)
        if first[0] <= 0:
            continue
        gain = folds.gain(first, lambda fit, split, a=alpha: machine_scores(fit, split, a))
        if _confirmed(gain) and gain[0] > best_gain:
            best, best_gain = alpha, gain[0]
    return best, best_gain


def machine_start(data: EpisodeSet, n_modes: int, softening: float = MACHINE_START_SOFTENING,
                  tree: PrefixTree | None = None):
    """The mode controller's start (b0, pi, T, as :class:`ModeControllerEM` lays them out) from the
    machine of ``data``'s merged histories with ``n_modes`` states, the strictest level of
    ``MERGE_ALPHAS`` that gives that many; None where no level does. The machine starts in state
    0, acts with its counted frequencies and moves deterministically: each is mixed with the
    uniform distribution by ``softening``. ``tree``: ``data``'s prefix tree (None: built here),
    whose merges are kept with it (:func:`_merged`) for the next number of modes."""
    tree = PrefixTree.from_episodes(data) if tree is None else tree
    for a in sorted(MERGE_ALPHAS):  # from the strictest: the fewest states
        machine = _merged(tree, a)
        if machine.n_states > n_modes:
            return None
        if machine.n_states == n_modes:
            break
    else:
        return None
    k, n_obs, n_act = machine.pi.shape
    keep = 1.0 - softening
    b0 = keep * np.eye(k)[0] + softening / k
    pi = (keep * machine.pi + softening / n_act).reshape(k * n_obs, n_act)
    T = keep * np.eye(k)[machine.delta] + softening / k  # (K, O, A, K)
    return b0, pi, T


def _merged(tree: PrefixTree, alpha: float) -> StateMachine:
    """``merge_states(tree, alpha)``, kept with the tree: the EM candidate's scan starts EM from
    the machines of one tree for every number of modes it tries."""
    return tree.derived(f"merge_states {alpha!r}", lambda t: merge_states(t, alpha))


class ModesFromMachine:
    """The EM candidate's learner, ``fit(data) -> self``: :class:`ModeControllerEM` of ``n_modes``
    modes with the EM candidate's settings from its ``EM_RESTARTS`` random starts and, where
    merging the histories gives a machine of ``n_modes`` states (:func:`machine_start`), from
    that machine too; the fit with the higher training log-likelihood is kept (``model_``,
    ``log_likelihood_``), and ``runs_`` holds (b0, pi, T) of every run, for the machine made
    from them (:class:`ModesMachine`).

    Why: the machine is the deterministic case of the mode controller, and merging finds it
    without EM's local optima; from random starts EM stopped far below it (grid-observation-flip
    at 1000 steps, 20 training sets: with the machine's start the likelihood was as high or
    higher on every one, by up to 15.6 nats, and the RMSD fell from 0.0875 to 0.0424 on one;
    docs/ppr.md, "The mode controller from the machine")."""

    def __init__(self, n_modes: int = 2) -> None:
        self.n_modes = n_modes

    def fit(self, data: EpisodeSet, tree: PrefixTree | None = None) -> ModesFromMachine:
        """Fit on ``data``; ``tree`` is its prefix tree where the caller has it (None: built)."""
        k = self.n_modes
        start = machine_start(data, k, tree=tree)
        em = ModeControllerEM(n_modes=k, n_restarts=EM_RESTARTS, max_iter=EM_MAX_ITER, tol=EM_TOL,
                              smoothing=EM_SMOOTHING, seed=EM_SEED,
                              extra_inits=() if start is None else (ModeControllerEM.layout(*start),)).fit(data)
        self.runs_ = [ModeControllerEM.unlayout(r.initial, r.psi, r.eta, k) for r in em.restarts_]
        self.model_, self.modes_, self.log_likelihood_ = em.model_, em.modes_, em.log_likelihood_
        return self


@dataclass
class _Seen:
    """Episodes over the observation ids they show (``data``; no unseen id: the mode controller
    has K states per observation, and EM's work grows with their square), those ids (``ids``)
    and the prefix tree of ``data`` (``tree``), made once for every number of modes tried."""

    data: EpisodeSet
    ids: np.ndarray
    tree: PrefixTree

    @classmethod
    def of(cls, fit: EpisodeSet) -> _Seen:
        small, used = fit.over_seen_observations()
        return cls(small, used, PrefixTree.from_episodes(small))


def _mode_fit(fit: EpisodeSet | _Seen, n_modes: int) -> tuple[ModesFromMachine, np.ndarray]:
    """The EM candidate's mode controller of ``n_modes`` modes learned on ``fit``'s observations
    seen (:class:`_Seen`, which ``fit`` may already be): the fitted :class:`ModesFromMachine`
    (its modes and runs over the ids seen) and those ids."""
    seen = fit if isinstance(fit, _Seen) else _Seen.of(fit)
    return ModesFromMachine(n_modes).fit(seen.data, seen.tree), seen.ids


def _controller_ppr(fit: EpisodeSet, learner: ModesFromMachine, seen: np.ndarray) -> PPRModel:
    """The mode controller ``learner`` learned on ``fit`` (whose observation ids ``seen`` occur)
    written as a PPR (:func:`em_controller`)."""
    return modes_to_ppr(*learner.modes_, fit.observations, fit.actions, seen)


def _machine_of_runs(learner: ModesFromMachine, used: np.ndarray, tree: PrefixTree) -> StateMachine:
    """Of the machines made from each EM run of ``learner`` (fitted over the ids ``used``;
    :func:`learning.ppr_merge.machine_of_modes` on ``tree``, a mode staying where an
    observation is never seen) and the machine of as many states grown by splitting states
    (:func:`learning.ppr_merge.grown_machines`), the one most likely on ``tree``'s episodes. By
    the machine's own likelihood, not the mode controller's: the run EM prefers can move at
    random where another run's moves are the teacher's. Why the grown one too: EM's runs stop in
    local optima that splitting states gets past (random-3-2 at 3000 steps: 2.40 -> 1.00 times
    the oracle; docs/ppr.md, "Machines grown by splitting states")."""
    k = learner.n_modes
    best, best_ll = None, -np.inf
    machines = []
    for b0, _, T_seen in learner.runs_:
        T = np.broadcast_to(np.eye(k)[:, None, None, :], (k, tree.n_observations, tree.n_actions, k)).copy()
        T[:, used] = T_seen
        machines.append(machine_of_modes(tree, b0, T))
    machines += grown_machines(tree, k)[:1]
    for machine in machines:
        ll = machine_log_likelihood(tree, machine)
        if ll > best_ll:
            best, best_ll = machine, ll
    return best


def em_controller(fit: EpisodeSet, n_modes: int = 2):
    """The EM candidate of ``n_modes`` modes learned on ``fit``: the mode controller
    (:class:`ModesFromMachine`, seeded: the same episodes give the same controller), written as
    a PPR (:func:`learning.ppr_variants.modes_to_ppr`, exact; the core tests searched over the
    observations seen; an observation never seen gets zero parameters, as in the counting model:
    a uniform prediction and eq. 4's restart, not the controller's guess from its modes).
    Returns (PPR model, number of FSC states)."""
    learner, seen = _mode_fit(fit, n_modes)  # fitted on the ids that occur (a route segment shows about ten of 272)
    return _controller_ppr(fit, learner, seen), n_modes * len(seen)


def em_states(data: EpisodeSet, n_modes: int = 2) -> int:
    """The EM candidate's number of FSC states on ``data`` with ``n_modes`` modes: that many per
    observation seen."""
    return _states(_observations_seen(data), n_modes)


def _observations_seen(data: EpisodeSet) -> int:
    return len(np.unique(data.steps()[:, 0]))


def _states(observations_seen: int, n_modes: int) -> int:
    return n_modes * observations_seen


def em_mode_counts(data: EpisodeSet) -> list[int]:
    """The numbers of modes the EM candidate may have on ``data``: 2 to ``EM_MAX_MODES``, those
    within ``EM_MAX_STATES`` FSC states and ``EM_MAX_WORK`` of work (:func:`em_work`); none where
    no episode has a step after another (in episodes of one step a mode carries nothing, and the
    mixture of the modes' actions is the counts' prediction again, won by a smoothing's worth, a
    few standard errors of a difference that small)."""
    if max(len(e) for e in data.episodes) < 2:
        return []
    seen, distinct = _observations_seen(data), _distinct_steps(data)
    out = []
    for k in range(2, EM_MAX_MODES + 1):
        if _states(seen, k) > EM_MAX_STATES or _work(distinct, k) > EM_MAX_WORK:  # each counted once
            break
        out.append(k)
    return out


def em_tried(data: EpisodeSet) -> bool:
    """Whether the EM candidate is learned on ``data``: where it may have two modes or more
    (:func:`em_mode_counts`)."""
    return bool(em_mode_counts(data))


def em_work(data: EpisodeSet, n_modes: int) -> int:
    """EM's work per iteration on ``data`` with ``n_modes`` modes, up to a constant: the steps of
    its distinct episodes (EM merges repeated ones) times (``n_modes`` + 2) squared."""
    return _work(_distinct_steps(data), n_modes)


def _distinct_steps(data: EpisodeSet) -> int:
    return sum({e.tobytes(): len(e) for e in data.episodes}.values())


def _work(distinct_steps: int, n_modes: int) -> int:
    return distinct_steps * (n_modes + 2) ** 2


def _em_scores(fit: EpisodeSet, val_tree: PrefixTree, n_modes: int = 2) -> np.ndarray:
    model, _ = em_controller(fit, n_modes)
    return held_out_scores(val_tree, model.initial, model.m_oa, model.m_oaq)


class EMCandidate:
    """The EM candidate on the fixed fifth, learned on the four fifths for each number of modes
    it may have (:func:`em_mode_counts`), from 2 up until one more mode predicts the fifth better
    neither as the mode controller nor as its machine: ``n_modes`` and ``scores`` (held-out
    scores per node) of the mode controller, ``machine_modes``, ``machine`` and
    ``machine_scores`` of the machine made from it (:func:`learning.ppr_merge.machine_of_modes`;
    None where no number is tried), each the fewest modes within one standard error of its best
    (:func:`within_one_se`, the rule the number of core tests is chosen by). ``fifth_scores``
    holds the totals, by number of modes: (controller, machine), and ``machines`` each number's
    machine with its scores per node (:meth:`add_every_machine` offers them all where the counts
    are the model to beat). Chosen once and shared by every
    comparison the candidates enter; the folds learn them with those numbers of modes.
    ``mode_counts`` are the numbers of modes to try (None: :func:`em_mode_counts` of ``data``),
    ``depth`` the depth of the folds' prefix trees (the learner's; None: every step).

    Why chosen and not fixed: a teacher of three or four modes is predicted by the mode controller
    of two at three to five times the oracle's RMSD, and the fifth picks the teacher's number on
    the teachers drawn at random that the machines miss (docs/ppr.md, "Teachers drawn at
    random"). Why the fewest within one standard error: the modes' parameters grow with their
    square, and past the teacher's number they fit noise; the fifth of a small set cannot tell
    (three-mode at 1000 steps, second set: four modes scored best and predict at 0.104, where
    the oracle is at 0.036)."""

    def __init__(self, data: EpisodeSet, split: tuple[PrefixTree, PrefixTree], mode_counts=None,
                 depth=None) -> None:
        self.data, (fit_tree, self.val_tree), self.depth = data, split, depth
        val_tree = self.val_tree
        fit = four_fifths(data)
        seen = _Seen.of(fit)
        self.fifth_scores: dict[int, tuple[float, float]] = {}
        controllers, machines = {}, {}
        for k in em_mode_counts(data) if mode_counts is None else mode_counts:
            before = np.max(list(self.fifth_scores.values()), axis=0) if self.fifth_scores else (-np.inf, -np.inf)
            learner, used = _mode_fit(seen, k)  # one EM fit for both
            model = _controller_ppr(fit, learner, used)
            controllers[k] = held_out_scores(val_tree, model.initial, model.m_oa, model.m_oaq)
            machine = _machine_of_runs(learner, used, fit_tree)
            _, initial, m_oa, m_oaq = machine_to_ppr(machine)
            machines[k] = (machine, held_out_scores(val_tree, initial, m_oa, m_oaq))
            now = (float((val_tree.count * controllers[k]).sum()), float((val_tree.count * machines[k][1]).sum()))
            self.fifth_scores[k] = now
            if now[0] <= before[0] and now[1] <= before[1]:
                break
        self.n_modes = self._fewest({k: lp for k, lp in controllers.items()})
        self.scores = controllers.get(self.n_modes)
        self.machine_modes = self._fewest({k: lp for k, (_, lp) in machines.items()})
        self.machine, self.machine_scores = machines.get(self.machine_modes, (None, None))
        self.machines = machines  # per number of modes learned: (its machine, held-out scores per node)

    def _fewest(self, node_scores: dict[int, np.ndarray]) -> int | None:
        if not node_scores:
            return None
        best = max(node_scores.values(), key=lambda lp: float((self.val_tree.count * lp).sum()))
        return min(k for k, lp in node_scores.items()
                   if _same_scores(lp, best) or within_one_se(self.val_tree.count, best, lp))

    def fold_scores(self, fit: EpisodeSet, split: tuple[PrefixTree, PrefixTree]) -> np.ndarray:
        """The mode controller learned on a fold's four fifths ``fit``, scored on its fifth."""
        return _em_scores(fit, split[1], self.n_modes)

    def free_parameters(self) -> int:
        return free_parameters(self.val_tree.n_observations, self.val_tree.n_actions, modes=self.n_modes)

    def add_machine(self, merged: MergeCandidates, max_core_tests: int) -> None:
        """The machine made from the mode controller, as a candidate beside the merged ones (key
        :class:`ModesMachine`), within the bounds :func:`merge_candidates` applies (where it is
        kept, the learner relearns it with :meth:`modes_over_folds`' number of modes)."""
        if self.machine_modes is not None:
            self._add(merged, self.machine_modes, max_core_tests)

    def modes_over_folds(self, max_core_tests: int | None = None) -> int | None:
        """The number of modes of the machine made from the mode controller, where that machine
        (of the fifth's number, :meth:`add_machine`) is kept against the refined PPR of two or
        more core tests: the fifth's (``machine_modes``) unless a machine of fewer modes is
        within ``ONE_TEST_MARGIN`` standard errors of its machine on the fifth, or one of more
        modes (and at most ``max_core_tests`` states, :meth:`add_machine`'s bound) scored above
        it there; then, of those numbers and the fifth's, the fewest whose
        machine is within one standard error of the best's over five folds
        (:func:`fewest_within_one_se`, each number's machine learned on a fold's four fifths as
        on the fifth's).

        Why: the fifth tells machines of close sizes apart by a few steps. More modes than the
        teacher's fit its noise: on a 2-mode teacher of the ring world with 2 observations at
        3000 steps (drawn at random, not one the learner was built on; docs/ppr.md, "The
        machine's number of modes over five folds") it put the machine of 3 modes 1.4 above that
        of 2 on both training sets, beyond one standard error, and the default kept it at 2.6 and
        2.1 times the oracle's RMSD; five folds put the machine of 2 modes, the oracle's equal on
        fresh steps, ahead. And fewer than the teacher's miss its memory: on a 3-mode teacher of
        the grid world at 10,000 steps the fifth's rule kept 2 modes, 0.5 below 3's on the
        fifth, at 1.8 times the oracle; five folds put 3 ahead by 22.9 +- 5.7 (1.2 times). Why
        only for the machine kept: the folds cost an EM fit of each number on four more folds
        (asked of every machine candidate, they took 45 of 179 s in four tests of the suite
        whose models they did not change)."""
        chosen = self.machine_modes
        if chosen is None:
            return None
        count, scores = self.val_tree.count, self.machines[chosen][1]
        fewer = [k for k in sorted(self.machines) if k < chosen
                 and not _confirmed(_gain(count, scores, self.machines[k][1]))]
        more = [k for k in sorted(self.machines) if k > chosen and _gain(count, self.machines[k][1], scores)[0] > 0
                and (max_core_tests is None or self.machines[k][0].n_states <= max_core_tests)]
        numbers = fewer + [chosen] + more
        if numbers == [chosen]:
            return chosen
        folds = machines_over_folds(self.data, self.depth, self.val_tree, [self.machines[k][1] for k in numbers],
                                    [ModesMachine(k) for k in numbers])
        return numbers[fewest_within_one_se(folds) - 1]

    def add_every_machine(self, merged: MergeCandidates, max_core_tests: int) -> None:
        """Where the counts are the model to beat: the machine of every number of modes learned,
        each a candidate of its own (:meth:`add_machine`'s bounds), and not only the fewest
        within one standard error on the fifth. There each must beat the counts by
        ``ONE_TEST_MARGIN`` standard errors over five folds (:func:`machine_over_counts`), and
        the largest such gain chooses among them.

        Why: the fifth's rule picks among machines it cannot tell apart on a fifth of the
        steps, and the fewest it picks may not beat the counts where a larger one does. On
        second-right-flip at 3000 steps (the bench's second set) the fifth scored 2, 3 and 4
        modes' machines at -365.0, -362.6 and -364.1 and kept 2, which five folds put 1.1
        standard errors above the counts; 3's machine is 4.6 above them, and the default went
        from the counts (0.080 RMSD; the oracle 0.026) to it (0.045). Three candidates instead
        of one raise the chance that one passes the margin by luck: on the family's reactive
        null (72 sets of 300 to 6000 steps) none does (docs/ppr.md, "Every machine size against
        the counts")."""
        for k in self.machines:
            self._add(merged, k, max_core_tests)

    def _add(self, merged: MergeCandidates, n_modes: int, max_core_tests: int) -> None:
        m, scores = self.machines[n_modes]
        if m.n_states == 1 or m.n_states > max_core_tests:
            return
        if any(_same_scores(lp, scores) for lp in merged.node_scores.values()):
            # the same machine merged: one candidate, the merged one, whose folds merge as the
            # fifth's four fifths were (on two-back at 30,000 steps, second set, the machine
            # made from the mode controller of 5 modes, learned on the folds, lost five folds to
            # the context controller, the same machine merged won them; 0.0126 against the
            # oracle's 0.0063); where no level splits all the episodes into as many states, its
            # fit on them is this one's (final_machine)
            return
        merged.add(ModesMachine(n_modes), m, self.val_tree)


def em_over_counts(em: EMCandidate, counts_scores: np.ndarray, folds: OtherFolds) -> float:
    """Where discovery proposes one core test: the five-fold gain of the EM candidate ``em``
    over the counts where it is beyond ``ONE_TEST_MARGIN`` standard errors, -inf otherwise (the
    rule the machines and the context controller meet; the fixed fifth screens first, a higher
    score than the counts').

    Why: a teacher whose mode switches at random (random-switch at 1000 steps) leaves discovery at
    one core test, and neither the merged machines (deterministic in the history) nor the context
    controller beat the counts by the margin, while EM's controller with two states per
    observation does on some training sets (3.4 and 3.6 standard errors over five folds where the
    counts predict at 0.14 and it at 0.08). On the family's reactive null it loses to the counts
    (its largest gain on 36 sets 0.86 standard errors; ``scripts/memory_evidence.py --null``)."""
    first = _gain(em.val_tree.count, em.scores, counts_scores)
    if first[0] <= 0:
        return -np.inf
    gain = folds.gain(first, em.fold_scores)
    return gain[0] if _confirmed(gain) else -np.inf


def _same_scores(a: np.ndarray, b: np.ndarray) -> bool:
    """Held-out scores per node equal to rounding: the same predictions (the same machine learned
    two ways differs in the last bits of its PPR)."""
    return bool(np.allclose(a, b, rtol=0.0, atol=1e-9))


def em_beats_choice(em: EMCandidate, depth, choice_scores: np.ndarray,
                    choice_of_fold: Callable[[EpisodeSet, tuple[PrefixTree, PrefixTree]], np.ndarray],
                    choice_parameters: int) -> bool:
    """Where discovery proposes more than one core test: whether the EM candidate ``em`` is kept
    instead of the choice among the others (the refined PPR, the context controller or the machine
    made from the mode controller; not a merged machine, see the learner), by :func:`choose`'s rule applied to the sums over five folds:
    where it predicts held-out episodes better by more than one
    standard error, or where it is the simpler model (fewer free parameters than the choice's
    ``choice_parameters``, :func:`free_parameters`) and the choice is not better by more than
    one standard error. ``choice_scores`` are the choice's held-out scores per node on the fixed
    fifth, ``choice_of_fold(fit, split)`` the same choice learned on a fold's four fifths and
    scored on its fifth. The fixed fifth screens first: the folds run only where it does not find
    the EM candidate worse by more than ``ONE_TEST_MARGIN`` standard errors (where it is sure, as
    in :func:`machine_over_ppr`).

    Why five folds and not the fifth alone: the fifth chose the number of core tests, so the
    refined PPR's score on it is the best of several, and on slow random switches (3000 and
    10,000 steps, four training sets) the fifth scored the mode controller below the PPR every
    time (by 0.1 to 1.4, within 1.3 standard errors; with the add-one smoothing it had then)
    while on fresh traversals it predicts at 0.017 to 0.038 against 0.020 to 0.063 (docs/ppr.md,
    "The mode controller").

    Why a candidate here at all: a mode that switches at random leaves discovery several core
    tests, and the refined PPR of them, a class with |O||A|N^2 parameters and no notion of a
    mode, stays near 2.3 to 3 times the oracle, where the mode controller of two modes is at 1.6
    to 2.

    Why the simpler model where five folds cannot tell: the rule :func:`choose` and
    :func:`machine_over_ppr` apply. Asking the simpler mode controller to win by a standard error
    kept the refined PPR on slow-switch at 3000 steps (second set: the mode controller ahead by
    0.6 with a standard error of 3.8) at 0.055 RMSD, where the mode controller predicts at 0.027
    (docs/ppr.md, "The simpler model where five folds cannot tell"). And why the fifth screens
    only where it is sure: it is the fifth the choice's rank was chosen on, and at one standard
    error it refused the mode controller on slow-switch at 10,000 steps (first set: behind by 1.1
    standard errors), which five folds then keep (ahead by 0.7) at 0.019 RMSD, where the refined
    PPR predicts at 0.024."""
    first = _gain(em.val_tree.count, em.scores, choice_scores)
    if first[0] < -ONE_TEST_MARGIN * np.sqrt(first[1]):
        return False  # the fifth is sure
    gain = OtherFolds(em.data, depth, choice_of_fold).gain(first, em.fold_scores)
    return _kept_by_one_se_rule(gain, em.free_parameters() < choice_parameters)


def tests_scores(split: tuple[PrefixTree, PrefixTree], tests, max_history, refit_iterations: int,
                 refine_iterations: int = 0, refine_on: bool = False) -> np.ndarray:
    """The held-out scores per node of the PPR of ``tests`` (all of them) learned on the split's
    four fifths as the rank selection learns it (:func:`select_rank`), refined with
    ``refine_on``."""
    fit_tree, val_tree = split
    initial, m_oa, m_oaq, _, _ = _rank_candidate(fit_tree, columns_for(fit_tree, tests), len(tests), max_history,
                                                 refit_iterations, refine_iterations, refine_on)
    return held_out_scores(val_tree, initial, m_oa, m_oaq)


def beats_counts_over_folds(folds: OtherFolds, to_beat: float, first: tuple[float, float]) -> bool:
    """Whether the context controller beats the PPR of one core test (the per-observation
    counts) by more than ``ONE_TEST_MARGIN`` standard errors over five folds, and by more than
    ``to_beat`` (the five-fold gain of the machine :func:`machine_over_counts` chose; -inf when
    none): ``first`` is the fixed fifth's (gain, variance) (:func:`_gain`), folds 1 to 4 are
    learned and scored here (only where the fifth's gain is positive: on reactive data from
    3000 steps it never was).

    Why a margin of its own: with one core test proposed the two models nearly nest (an order-0
    controller is the counts per observation, smoothed), so on a reactive teacher the fifth's
    gain is about as often positive as negative, and one standard error is passed in about one
    fit in six by chance (Figure 3's obstacle fits: 14 of 160)."""
    gain = folds.gain(first, controller_fold_scores)
    return _confirmed(gain) and gain[0] > to_beat


def beats_machine_over_folds(data: EpisodeSet, depth, alpha: float, first: tuple[float, float]) -> bool:
    """Whether the context controller beats the merged-histories machine of level ``alpha`` by
    more than one standard error over five folds: ``first`` is the fixed fifth's (gain, variance)
    (:func:`_gain`), folds 1 to 4 are learned and scored here, each machine merged on its own
    four fifths as :func:`merge_candidates` merges them.

    Asked only where the fifth cannot tell the two (the gain within one standard error either
    way): on a route segment at 20 repetitions the fifth is 4 or 5 episodes, and on B -> C it
    chose the machine in two training sets of ten (one by 10 nats of the log score) that five folds reject by
    about 4 standard errors and that predicts 2 to 3 times worse on fresh traversals
    (docs/ppr.md, "The context candidate")."""
    folds = OtherFolds(data, depth, lambda fit, split: machine_scores(fit, split, alpha))
    total, var = folds.gain(first, controller_fold_scores)
    return bool(total > np.sqrt(var))


def machine_over_ppr(data: EpisodeSet, depth, split: tuple[PrefixTree, PrefixTree], ppr_scores: np.ndarray,
                     merged: MergeCandidates, tests, max_history, refit_iterations: int, refine_iterations: int,
                     refine_on: bool) -> float | None:
    """The merge level whose machine replaces the refined PPR of ``tests`` that the fifth chose
    over it (:func:`choose`), or None to keep the PPR. Asked of the machine the fifth scores best:
    where the PPR's gain over it on the fifth is within ``ONE_TEST_MARGIN`` standard errors, the
    two are compared over five folds (each learned on its fold's four fifths, the PPR refined as
    the rank selection refines it) and :func:`choose`'s rule is applied to the five folds' sums:
    the simpler (the machine, of fewer free parameters) where it is within one standard error of
    the PPR or above it.

    Why: the PPR's score on the fifth is the best of the numbers of core tests scored there,
    which biases that fifth toward it. On two-back at 30,000 steps the fifth preferred the PPR of
    3 core tests by 2.7 standard errors, five folds the machine of two-back's memory by 1.7, and
    the machine predicts fresh steps at 0.0050 RMSD against the PPR's 0.0114 (docs/ppr.md,
    "The machine against the refined PPR over five folds")."""
    if not merged.scores:
        return None
    alpha = max(merged.scores, key=merged.scores.get)
    machine = merged.node_scores[alpha]
    first = _gain(split[1].count, ppr_scores, machine)
    if first[0] > ONE_TEST_MARGIN * float(np.sqrt(first[1])):
        return None  # the fifth is sure
    folds = OtherFolds(data, depth, lambda fit, fold: machine_scores(fit, fold, alpha))
    total, var = folds.gain(first, lambda fit, fold: tests_scores(fold, tests, max_history, refit_iterations,
                                                                   refine_iterations, refine_on))
    n_obs, n_act = split[1].n_observations, split[1].n_actions
    simpler = (free_parameters(n_obs, n_act, machine_states=merged.sizes[alpha])
               < free_parameters(n_obs, n_act, ppr_rank=len(tests)))
    return alpha if simpler and total <= float(np.sqrt(var)) else None


def one_test_scores(split: tuple[PrefixTree, PrefixTree], tests, max_history,
                    refit_iterations: int) -> np.ndarray:
    """The held-out scores per node of the PPR of the one core test proposed, learned
    on the four fifths: what the context controller has to beat when no rank is selected."""
    return tests_scores(split, tests[:1], max_history, refit_iterations)


def _higher(counts: np.ndarray, node_scores: np.ndarray, best: np.ndarray) -> bool:
    """Whether ``node_scores`` has the higher held-out score."""
    w = counts.astype(np.float64)
    return float((w * node_scores).sum()) > float((w * best).sum())


def _beats(counts: np.ndarray, node_scores: np.ndarray, best: np.ndarray) -> bool:
    """Whether ``node_scores`` has the higher held-out score by more than one standard
    error of the per-step difference (:func:`within_one_se`)."""
    return _higher(counts, node_scores, best) and not within_one_se(counts, node_scores, best)


def _undecided(gain: tuple[float, float]) -> bool:
    """Whether a held-out gain and its variance (:func:`_gain`) are within one standard error of
    0, either way: the fifth cannot tell the two models apart."""
    total, var = gain
    return abs(total) <= float(np.sqrt(var))


class ContextCandidate:
    """The context controller (:class:`learning.ppr_variants.ContextPPRLearner`) learned on the
    four fifths of ``data``, scored on the fifth ``val_tree``, and its PPR cut at
    :func:`context_core_tests` of ``budget``: each built on first use and kept, so that the
    learner can ask :meth:`decide` against more than one choice (the choice of each number of
    core tests the five folds could keep) for the price of one. The five-fold verdicts against a
    machine (:func:`beats_machine_over_folds`) are kept too, one per merge level."""

    def __init__(self, data: EpisodeSet, val_tree: PrefixTree, budget: int | None = None, depth=None,
                 progress: Callable[[str], None] = silent) -> None:
        self.data = data
        self.val_tree = val_tree
        self.budget = budget
        self.depth = depth
        self.progress = progress  # told as each part is built (learn's bar)
        self._fit = self._controller = self._ppr_scores = None
        self._over_machine: dict[float, bool] = {}

    def controller(self):
        """(the learner, its held-out scores per node)."""
        if self._controller is None:
            self.progress("the context controller: its cross-validation")
            self._fit = four_fifths(self.data)
            self._controller = _controller(self._fit, self.val_tree)
        return self._controller

    def ppr_scores(self) -> np.ndarray:
        """The held-out scores per node of the controller's PPR, cut at the budget."""
        if self._ppr_scores is None:
            learner, _ = self.controller()
            fit = self._fit
            self.progress(f"the context controller: its PPR ({learner.n_states_} contexts)")
            model = learner.to_ppr(fit.observations, fit.actions, context_core_tests(fit, self.budget))
            self._ppr_scores = held_out_scores(self.val_tree, model.initial, model.m_oa, model.m_oaq)
        return self._ppr_scores

    def _beats_machine_over_folds(self, alpha: float, gain: tuple[float, float]) -> bool:
        # the fifth's gain over a machine depends on its level alone, so one verdict per level
        if alpha not in self._over_machine:
            self._over_machine[alpha] = beats_machine_over_folds(self.data, self.depth, alpha, gain)
        return self._over_machine[alpha]

    def over_ppr(self, ppr_scores: np.ndarray, ppr_of_fold) -> tuple[np.ndarray, bool] | None:
        """Where more than one core test is kept and the choice is the refined PPR
        (``ppr_scores``, its held-out scores per node on the fifth): where the fifth cannot tell
        the controller from it, within ``ONE_TEST_MARGIN`` standard errors either way, five
        folds decide by :func:`choose`'s rule for the larger model: the controller is kept
        where it is ahead over the five folds by more than one standard error (its cut PPR then
        not behind the refined PPR on the fifth by more than one). ``ppr_of_fold(fit, split)``
        is the refined PPR learned on a fold's four fifths and scored on its fifth. Returns
        (the scores per node of what the controller gives, whether it is kept), or None where
        the fifth is sure and its verdict (:meth:`decide`) stands.

        Why: the fifth chose the PPR's number of core tests, so its score there is the best of
        several, and a fifth of few episodes is noisy either way. On B -> C alone at 20
        repetitions (seed 202: a fifth of 4 episodes) it refused the controller, behind by 1.1
        with a standard error of 1.7, which five folds put ahead by 103 (9.3) and which
        predicts fresh traversals at 0.224 against the PPR's 0.242; on three-back at 10,000
        steps, while the choice there was the strict level's refined PPR (a candidate since
        retired), it kept the controller of observations alone (ahead by 2.5, 2.2) over that
        PPR, which predicts better (0.017 against 0.023), where five folds could not tell them
        (+2.6, 6.4) and kept the PPR (docs/ppr.md, "Contexts of observations alone")."""
        _, lp = self.controller()
        first = _gain(self.val_tree.count, lp, ppr_scores)
        if abs(first[0]) > ONE_TEST_MARGIN * np.sqrt(first[1]):
            return None  # the fifth is sure
        self.progress("the context controller against the refined PPR over five folds")
        gain = OtherFolds(self.data, self.depth, ppr_of_fold).gain(first, controller_fold_scores)
        if not _kept_by_one_se_rule(gain, simpler=False):
            return lp, False
        lp = self.ppr_scores()
        return lp, not _beats(self.val_tree.count, ppr_scores, lp)

    def decide(self, best_scores: np.ndarray | None, over_folds=None, machine: float | None = None):
        """The held-out scores per node of the controller's PPR learned on the four
        fifths, and whether it is to be kept: its held-out score beats
        ``best_scores`` (the choice among the refined PPR and the machines) by more than one
        standard error of the per-step difference. A margin the other choices do without: the
        controller is a family of its own, chosen by its own cross-validation on the same four
        fifths, and on small data it could win the fifth by a nat of the log score while predicting far worse
        (docs/ppr.md, "The context candidate"). The controller itself is scored first: its PPR,
        cut to fewer core tests than its rank, predicts no better than it, so where the
        controller does not win the PPR is not built. ``over_folds`` (given the fifth's (gain,
        variance), whether five folds confirm, :func:`beats_counts_over_folds`) is the decision
        of the one-core-test case; there the fifth only screens (a higher score, no margin),
        because the fifth of 20 episodes (5 of them) can refuse by chance what five folds
        confirm (E -> F at 20 repetitions, with the log score: +6.4 nats, 0.6 standard errors on
        the fifth).
        ``machine``, the merge level when the choice is that machine: where the fifth cannot tell
        the controller from it, within one standard error either way, five folds decide
        (:func:`beats_machine_over_folds`), and the cut PPR is then kept unless the fifth finds it
        worse than the machine by more than one. (None, False) when there is no choice to beat."""
        if best_scores is None:
            return None, False
        val_tree = self.val_tree
        # with the five folds to decide, the fifth only screens: a higher score is enough there
        fifth = _beats if over_folds is None else _higher
        _, lp = self.controller()
        gain = _gain(val_tree.count, lp, best_scores)  # the fifth's, for the folds to add to
        by_folds = machine is not None and _undecided(gain)
        if by_folds:
            if not self._beats_machine_over_folds(machine, gain):
                return lp, False
        elif not fifth(val_tree.count, lp, best_scores):
            return lp, False
        if over_folds is not None and not over_folds(gain):
            return lp, False
        lp = self.ppr_scores()
        if by_folds:
            return lp, not _beats(val_tree.count, best_scores, lp)
        return lp, fifth(val_tree.count, lp, best_scores)


def same_size_over_folds(data: EpisodeSet, depth, split: tuple[PrefixTree, PrefixTree],
                         merged: MergeCandidates, key):
    """Of the machine candidate ``key`` and those of ``merged`` with as many states that the
    fifth cannot tell from it (none beyond one standard error below, :func:`within_one_se`),
    the one with the highest held-out score summed over five folds (each learned on a fold's
    four fifths as on the fifth's, :func:`machine_scores`); ``key`` where it has no such rival.

    Why: machines of one size have as many free parameters, so :func:`choose` keeps the higher
    on the fifth, by however little. On a 3-mode teacher of the grid world at 10,000 steps
    (drawn at random, docs/ppr.md, "Machines of one size over five folds") the fifth put the
    merged machine of 3 states 0.4 above the machine of the mode controller of 3 modes; five
    folds put the latter ahead by 8.0 +- 4.5, and learned on all the episodes it predicts at
    0.0131 against the merged one's 0.0264 (the oracle 0.0102). Not the likelier of the two on
    all the episodes: that picks the other way where five folds and fresh steps agree with the
    fifth (a 4-mode teacher at 3000 steps: 0.2 nats likelier, 0.0355 against 0.0306)."""
    count, K = split[1].count, merged.sizes[key]
    rivals = [k for k in merged.sizes if k != key and merged.sizes[k] == K
              and within_one_se(count, merged.node_scores[key], merged.node_scores[k])]
    if not rivals:
        return key
    keys = [key] + rivals
    folds = machines_over_folds(data, depth, split[1], [merged.node_scores[k] for k in keys], keys)
    return keys[int(np.argmax(fold_totals(folds)))]


def final_machine(tree: PrefixTree, alpha: float, n_states: int, data: EpisodeSet | None = None) -> StateMachine:
    """The machine of all the episodes with as many states as the held-out fifth chose: the
    number of states is what the fifth judged, and a level that splits the four fifths
    into K states can split more data into more (on a teacher whose memory is not finite
    state the machine grows with data). Where no level gives K states: the machine made from
    the mode controller of K modes learned on ``data`` (the tree's episodes;
    :class:`ModesMachine`) where EM may have K modes there and it gives K states, else the
    level chosen. Why: on random-3-2 at 10,000 steps (second set) the fifth chose 3 states
    merged at one level, no level split all the episodes into 3, and the level's 2 states
    predicted at 0.0699, where the teacher's 3 modes give the oracle's 0.0095."""
    chosen = merge_states(tree, alpha)
    if chosen.n_states != n_states:
        for a in sorted(MERGE_ALPHAS):
            if a != alpha:
                m = merge_states(tree, a)
                if m.n_states == n_states:
                    return refine_transitions(tree, m)
        if data is not None and n_states in em_mode_counts(data):
            modes = ModesMachine(n_states).learn(data, tree)
            if modes.n_states == n_states:
                return modes
    return refine_transitions(tree, chosen)
