"""The PPR learner (paper Algorithm 1, section 5.2, and the default's steps beyond it): a thin
estimator that runs the steps, each in its own module.

1. Counting: the Trial / Success counts of every prefix (:class:`learning.counting.PrefixTree`)
   and the policy matrix's columns from them (:mod:`learning.policy_matrix`, line 1).
2. Core-test discovery (:func:`learning.ppr_discovery.discover`, lines 2-8), by regressions of
   extension columns on the core columns (:mod:`learning.ppr_regression`).
3. Model selection on a held-out fifth of the episodes (:mod:`learning.ppr_select`): how many of
   the discovered core tests to keep, whether the merged-histories machine
   (:mod:`learning.ppr_merge`) predicts better, and whether the context controller
   (:mod:`learning.ppr_variants`) predicts better still by more than one standard error (where
   discovery proposes one core test, the machines, the controller and the stochastic controller
   learned by EM are scored against the counts, and five folds must agree).
4. Parameters (:mod:`learning.ppr_parameters`, lines 9-10): least squares against the core set,
   then a refit on the model's own filtered states.
5. The likelihood refinement (:mod:`learning.ppr_refine`) of eq. 4 and eq. 5, whose batched
   forward pass over the data is :mod:`learning.tree_filter`.

Before all of these, episodes whose observations never meet are split into groups learned apart
(:mod:`learning.ppr_components`).

docs/ppr.md gives the reasons and the measurements; docs/paper-map.md maps each step to its
function.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable
from functools import partial

import numpy as np

from learning.counting import PrefixTree
from learning.episodes import EpisodeSet
from learning.errors import UserInputError
from learning.ppr import PPRModel
from learning.ppr_components import block_diagonal, observation_groups
from learning.ppr_discovery import discover
from learning.ppr_merge import machine_to_ppr
from learning.ppr_parameters import counting_parameters
from learning.ppr_refine import refine_from_two_starts
from learning.ppr_select import (
    MAX_CONTEXT_PARAMETERS,
    ContextCandidate,
    EMCandidate,
    ModesMachine,
    beats_counts_over_folds,
    choose,
    context_core_tests,
    context_parameters,
    controller_fold_scores,
    em_beats_choice,
    em_controller,
    em_mode_counts,
    em_over_counts,
    final_machine,
    free_parameters,
    held_out_scores,
    held_out_split,
    machine_over_counts,
    machine_over_ppr,
    machine_scores,
    merge_candidates,
    one_test_folds,
    one_test_scores,
    ranks_over_folds,
    same_size_over_folds,
    select_rank,
    silent,
    tests_scores,
    within_one_se,
)
from learning.ppr_variants import ContextPPRLearner


class PPRLearner:
    """Estimator of a PPR from episodes (scikit-learn style: ``fit(data)`` returns ``self``).

    Parameters are stored unchanged. ``method`` is ``"gauss-jordan"`` (Algorithm 1) or ``"svd"``;
    ``epsilon`` None takes the cutoff from the sampling noise of the counts, a number is the
    paper's fixed pivot cutoff (0.9 in section 6.2). ``max_history`` and ``max_test`` bound what is
    counted: the histories used as rows and the tests discovery proposes (the prefix tree is cut
    at their sum); ``max_core_tests`` bounds the core tests discovery finds and a merged machine's
    states. They do not bound the core tests of a controller written as a PPR (a merged machine,
    the context or the mode controller): its exact conversion has the tests its states need,
    however long, and the context controller's PPR is bounded by ``max_context_parameters``
    instead (docs/ppr.md, "Limits"). ``alpha`` is the
    false-discovery level of the noise cutoff over all candidates of one round.
    ``refit_iterations`` bounds the refit on the model's own states; ``select_rank`` (None: on
    when ``epsilon`` is None) cuts the core tests found to the number that best predicts a fixed
    held-out fifth of the episodes; discovery then proposes them at the looser level
    ``candidate_alpha``, and the number kept is a prefix of that order.
    ``refine`` (None: on with the noise cutoff) ends with the
    likelihood refinement (learning/ppr_refine.py). ``merge`` (None: on with the noise cutoff)
    also learns the merged-histories machine (learning/ppr_merge.py) at each level of
    ``learning.ppr_select.MERGE_ALPHAS`` when discovery proposes more than one core test, and
    keeps it, written as a linear PPR, where it predicts the held-out fifth better than the
    refined PPR. ``context`` (None: on with the noise cutoff) also learns the context
    controller of :class:`learning.ppr_variants.ContextPPRLearner` on the same four fifths,
    written as a PPR of at most ``max_context_parameters`` stored parameters (None:
    ``learning.ppr_select.MAX_CONTEXT_PARAMETERS``),
    and keeps it where it predicts the held-out fifth better than the choice among the others by
    more than one standard error; where that choice is the refined PPR of two or more core tests
    and the fifth cannot tell the two within ``learning.ppr_select.ONE_TEST_MARGIN`` standard
    errors, where it predicts better by more than one over five folds
    (:meth:`learning.ppr_select.ContextCandidate.over_ppr`). Where discovery proposes one core test (a reactive teacher's
    case; with ``context`` on) the machines, the controller and, with ``em`` (None: on with the
    noise cutoff), the mode controller learned by EM
    (:func:`learning.ppr_select.em_controller`: hidden modes, acting on the current
    observation, written as a PPR; its number of modes chosen on the fifth,
    :class:`learning.ppr_select.EMCandidate`) are scored against the per-observation counts, and the five
    folds must confirm a gain by ``learning.ppr_select.ONE_TEST_MARGIN`` standard errors; of the
    machines and the EM controller confirmed, the one with the largest five-fold gain is the
    choice, which the context controller must exceed. Where more core tests are kept, the mode
    controller replaces the choice among the others by the one-standard-error rule over five
    folds: where it predicts held-out episodes better by more than one standard error, or, the
    simpler, not worse by more than one (:func:`learning.ppr_select.em_beats_choice`).
    ``groups`` (None: on with the noise cutoff) first splits the episodes into groups whose
    observations never meet (:mod:`learning.ppr_components`), learns each group apart with these
    same parameters (``max_core_tests`` and the candidates' budgets then hold per group) and
    writes the models as one block-diagonal PPR that runs each group's model exactly; the groups
    share the context budget in proportion to their steps, the smallest first, each passing on
    what it does not use.

    Learned attributes: ``model_`` (a :class:`~learning.ppr.PPRModel`), ``core_tests_``, ``rank_``,
    ``pivots_``, ``discovered_tests_`` (before the cut), ``validation_scores_`` (held-out
    score per number of core tests: the quadratic score of the fifth's steps,
    :func:`~learning.ppr_select.held_out_scores`), ``cross_validation_scores_`` (the same summed over
    five folds, when the fifth alone could not tell: empty otherwise), ``judged_model_kept_``
    (True where the refit on all the episodes predicted them worse than the refined PPR the
    fifth judged, learned on four fifths, which is then the model), ``tree_`` (the counts),
    ``n_steps_``;
    ``merge_scores_`` (held-out score per merge level tried), ``merge_alpha_`` and
    ``n_states_`` (the level and number of states of the machine kept, None when the refined
    PPR is kept); ``context_score_`` (the context candidate's held-out score: its PPR's
    where the controller won as itself and was converted, the controller's where it did not;
    None when not scored), ``context_first_steps_`` (where the context controller is kept, the
    number of first steps that got a controller of their own, 0 for one controller:
    :class:`~learning.ppr_variants.ContextPPRLearner`'s ``first_step_classes_``; None otherwise)
    and ``kept_`` (``"ppr"``, ``"machine"``, ``"em"`` (``n_states_`` is then
    the EM controller's number of states and ``n_modes_`` its number of modes, None otherwise) or ``"context"``: which candidate ``model_`` is;
    ``"groups"`` when the episodes were learned in groups: then ``groups_`` holds
    the learner of each group, in the order of their first episodes, with their own attributes,
    and only ``model_``, ``core_tests_``, ``rank_`` and ``n_steps_`` are set here; ``groups_`` is
    None otherwise).
    """

    def __init__(
        self, method: str = "gauss-jordan", epsilon: float | None = None,
        max_history: int | None = None, max_test: int | None = 8, max_core_tests: int = 64,
        alpha: float = 0.01, refit_iterations: int = 20, select_rank: bool | None = None,
        refine: bool | None = None, refine_iterations: int = 300, candidate_alpha: float | None = 0.2,
        merge: bool | None = None, context: bool | None = None, groups: bool | None = None,
        max_context_parameters: int | None = None, em: bool | None = None,
    ) -> None:
        self.method = method
        self.epsilon = epsilon
        self.max_history = max_history
        self.max_test = max_test
        self.max_core_tests = max_core_tests
        self.alpha = alpha
        self.refit_iterations = refit_iterations
        self.select_rank = select_rank
        self.refine = refine
        self.refine_iterations = refine_iterations
        self.candidate_alpha = candidate_alpha
        self.merge = merge
        self.context = context
        self.groups = groups
        self.max_context_parameters = max_context_parameters
        self.em = em

    def _check(self) -> None:
        if self.method not in ("gauss-jordan", "svd"):
            raise UserInputError(f"method must be 'gauss-jordan' or 'svd', got {self.method!r}")
        if self.epsilon is not None and not 0.0 < self.epsilon <= 1.0:
            raise UserInputError(f"epsilon must be in (0, 1], got {self.epsilon!r}")
        for name in ("max_history", "max_test"):
            v = getattr(self, name)
            if v is not None and v < 1:
                raise UserInputError(f"{name} must be at least 1, got {v!r}")
        if self.max_core_tests < 1:
            raise UserInputError(f"max_core_tests must be at least 1, got {self.max_core_tests!r}")
        if not 0.0 < self.alpha < 1.0:
            raise UserInputError(f"alpha must be in (0, 1), got {self.alpha!r}")
        if self.refine_iterations < 0:
            raise UserInputError(f"refine_iterations must be at least 0, got {self.refine_iterations!r}")
        if self.max_context_parameters is not None and self.max_context_parameters < 1:
            raise UserInputError(f"max_context_parameters must be at least 1, got {self.max_context_parameters!r}")

    def fit(self, data: EpisodeSet, progress: Callable[[str], None] | None = None) -> PPRLearner:
        """Learn a PPR from the episodes ``data``.

        Parameters
        ----------
        data : EpisodeSet
        progress : callable, optional
            Called with a few words as each stage of the fit begins ("refining 3 core tests"):
            a command's progress bar. Learning is the same with or without it.

        Returns
        -------
        self
        """
        from learning.episodes import check_episode_set  # the check every learner's fit shares

        progress = progress or silent

        check_episode_set(data)
        self._check()
        if data.n_steps == 0:
            raise UserInputError("the episodes hold no step to learn from")
        depth = None
        if self.max_history is not None and self.max_test is not None:
            depth = self.max_history + self.max_test
        self.groups_ = None
        groups = observation_groups(data) if (self.epsilon is None if self.groups is None else self.groups) else [[]]
        if len(groups) > 1:
            return self._fit_groups(data, groups, progress)
        progress("counting the histories")
        tree = PrefixTree.from_episodes(data, max_depth=depth)
        return self.fit_tree(tree, data.observations, data.actions, data, depth, progress)

    def _fit_groups(self, data: EpisodeSet, groups: list[list[int]],
                    progress: Callable[[str], None]) -> PPRLearner:
        """One learner per group of episodes whose observations never meet
        (:mod:`learning.ppr_components`), their models written as one block-diagonal PPR."""
        sets = [data.subset(g) for g in groups]
        names = [k for k in inspect.signature(PPRLearner.__init__).parameters if k != "self"]
        params = {k: getattr(self, k) for k in names} | {"groups": False}
        # one context budget for the whole model, shared by the groups as their steps are; the
        # smallest go first and pass on what they do not use (a group whose controller has few
        # contexts, or that keeps no controller), so the largest is cut no more than it must be
        left = MAX_CONTEXT_PARAMETERS if self.max_context_parameters is None else self.max_context_parameters
        left_steps = data.n_steps
        self.groups_ = [None] * len(sets)
        for done, k in enumerate(sorted(range(len(sets)), key=lambda k: (sets[k].n_steps, k))):
            share = max(1, left * sets[k].n_steps // left_steps)
            in_group = partial(_in_group, progress, f"group {done + 1} of {len(sets)}")
            self.groups_[k] = PPRLearner(**(params | {"max_context_parameters": share})).fit(sets[k], in_group)
            left = max(0, left - min(share, context_parameters(sets[k], self.groups_[k].rank_)))
            left_steps -= sets[k].n_steps
        self.model_ = block_diagonal([g.model_ for g in self.groups_], sets)
        self.core_tests_ = [list(t) for t in self.model_.core_tests]
        self.rank_ = len(self.core_tests_)
        self.n_steps_ = data.n_steps
        self.kept_ = "groups"
        return self

    def fit_tree(self, tree: PrefixTree, observations, actions, data: EpisodeSet | None = None,
                 depth: int | None = None, progress: Callable[[str], None] = silent) -> PPRLearner:
        """Discovery and parameters from a prefix tree, estimated or exact.

        With the episodes (``data``) and ``select_rank``, the core tests found are cut to the
        number that best predicts held-out episodes (a fixed fifth, learned on the others).
        """
        self._check()
        progress("discovering core tests")
        # By default only with the noise cutoff: a fixed epsilon is the paper's Algorithm 1 as is.
        select = self.epsilon is None if self.select_rank is None else self.select_rank
        alpha = self.alpha
        if (select and self.candidate_alpha is not None and data is not None and not tree.exact
                and len(data.episodes) >= 10):
            # the held-out fifth judges how many core tests the data support: discovery only
            # proposes them, at a looser level (docs/ppr.md)
            alpha = max(alpha, self.candidate_alpha)
        found = discover(tree, self.method, self.epsilon, self.max_history, self.max_test,
                         self.max_core_tests, alpha)
        tests, columns = list(found.core_tests), list(found.columns)
        self.discovered_tests_ = [list(t) for t in tests]
        self.validation_scores_: list[float] = []
        self.cross_validation_scores_: list[float] = []
        refine_on = (self.epsilon is None if self.refine is None else self.refine) and self.refine_iterations > 0
        held_out = data is not None and not tree.exact and len(tests) > 1 and len(data.episodes) >= 10
        iterations = 0
        self.refine_iterations_ = 0
        self.judged_model_kept_ = False
        self.context_first_steps_ = None
        merge_on = self.epsilon is None if self.merge is None else self.merge
        context_on = self.epsilon is None if self.context is None else self.context
        em_on = self.epsilon is None if self.em is None else self.em
        # one core test proposed: the machines and the context controller are scored against the
        # counts with evidence over five folds
        one_test = (context_on and data is not None and not tree.exact and len(tests) == 1
                    and len(data.episodes) >= 10)
        split = (held_out_split(data, depth)
                 if (held_out and (select or refine_on or merge_on or context_on)) or one_test else None)
        ranks = None
        if held_out and (select or refine_on):
            # where the context controller is a candidate, the five folds over the numbers of core
            # tests wait: they are run only if their choice could change the model (below)
            ranks = select_rank(split, tests, self.max_history, self.refit_iterations,
                                self.refine_iterations, select, refine_on, data, depth,
                                cross_validate=not context_on, progress=progress)
        self.merge_scores_: dict[float, float] = {}
        self.n_states_ = None
        self.n_modes_ = None
        merged = None
        # the mode controller by EM, and its machine, on the fifth (each number of modes learned once)
        mode_counts = em_mode_counts(data) if em_on and split is not None and (merge_on or context_on) else []
        em = EMCandidate(data, split, mode_counts, depth) if mode_counts else None
        if held_out and split is not None and merge_on:
            # merged histories against the refined PPR, on the same held-out fifth
            progress("merging histories")
            merged = merge_candidates(split, self.max_core_tests)
            if em is not None:
                em.add_machine(merged, self.max_core_tests)
            self.merge_scores_ = merged.scores
        candidate = (ContextCandidate(data, split[1], self.max_context_parameters, depth, progress)
                     if split is not None and context_on else None)

        def context_against(rank: int):
            """The choice among the refined PPR of ``rank`` core tests and the machines (the merge
            level or None, its held-out scores per node), and the context controller's verdict
            against it."""
            ppr_scores = ranks.node_scores.get(rank) if ranks is not None else None
            alpha = choose(split[1], ppr_scores, merged, rank) if merged is not None else None
            best = merged.node_scores[alpha] if alpha is not None else ppr_scores
            if candidate is None:
                return alpha, best, (None, False)
            return alpha, best, candidate.decide(best, machine=alpha)

        all_tests, judged = tests, {}

        def ppr_of_fold(kept_tests):
            """The refined PPR of ``kept_tests`` learned on a fold's four fifths, scored on its fifth."""
            return lambda fit, fold: tests_scores(fold, kept_tests, self.max_history, self.refit_iterations,
                                                  self.refine_iterations, refine_on)

        def context_verdict(rank: int):
            """:func:`context_against` of ``rank``, with the context controller's verdict from five
            folds where the choice is the refined PPR of two or more core tests and the fifth
            cannot tell the two apart (:meth:`ContextCandidate.over_ppr`)."""
            alpha, best, verdict = context_against(rank)
            if candidate is None or rank < 2 or alpha is not None or best is None:
                return alpha, best, verdict
            if rank not in judged:
                judged[rank] = candidate.over_ppr(best, ppr_of_fold(all_tests[:rank]))
            return alpha, best, verdict if judged[rank] is None else judged[rank]

        if ranks is not None and ranks.undecided:
            # The folds choose among the numbers the fifth scored. Where the controller beats the
            # choice of every one of them it is kept whatever they choose, so they are not run
            # (the same model, without their cost: 35 of 48 s on one whole route of 40
            # repetitions); otherwise they decide as always. Over the fifth's own choice, "beats"
            # is five folds' verdict where the fifth cannot tell.
            order = [ranks.keep] + [r for r in range(1, len(ranks.scores) + 1) if r != ranks.keep]
            if not (all(context_against(r)[2][1] for r in order) and context_verdict(ranks.keep)[2][1]):
                progress("five folds over the numbers of core tests")
                ranks = ranks_over_folds(ranks, split[1], data, depth, tests, self.max_history,
                                         self.refit_iterations, self.refine_iterations, refine_on)
        if ranks is not None:
            keep, self.validation_scores_ = ranks.keep, ranks.scores
            self.cross_validation_scores_ = ranks.cross_validation_scores
            tests, columns = tests[:keep], columns[:keep]
            iterations = ranks.iterations[keep - 1]
        alpha_merge, best_scores, (lp, keep_context) = context_verdict(len(tests))
        # the counts kept although discovery proposed more, and the fifth alone prefers a machine
        # or the context controller to them: those must beat the counts as where one test is
        # proposed, over five folds by ONE_TEST_MARGIN standard errors (a reactive obstacle
        # stream of 600 steps kept a machine of 3 states at 7 times the counts' RMSD; docs/ppr.md)
        counts_kept = ranks is not None and len(tests) == 1 and (alpha_merge is not None or keep_context)
        keep_em = False
        self.context_score_ = None
        over_folds = None
        if split is not None and (one_test or counts_kept):
            # the counts are the choice to beat: a machine or the EM controller, then the context
            # controller, each confirmed over five folds, the last only beyond the others' gain
            progress("five folds against the counts")
            best_scores = one_test_scores(split, tests, self.max_history, self.refit_iterations)
            folds = one_test_folds(data, depth, tests, self.max_history, self.refit_iterations)
            machine_gain = -np.inf
            if merge_on:
                if merged is None:
                    merged = merge_candidates(split, self.max_core_tests)
                    self.merge_scores_ = merged.scores
                if em is not None:  # every size: the folds against the counts choose among them
                    em.add_every_machine(merged, self.max_core_tests)
                alpha_merge, machine_gain = machine_over_counts(split[1], best_scores, merged, folds)
            if em is not None and one_test:  # not where the counts were kept over more tests
                em_gain = em_over_counts(em, best_scores, folds)
                if em_gain > machine_gain:  # the EM controller is the choice to beat now
                    alpha_merge, machine_gain, keep_em = None, em_gain, True
            over_folds = partial(beats_counts_over_folds, folds, machine_gain)
            lp, keep_context = (candidate.decide(best_scores, over_folds) if candidate is not None
                                else (None, False))
        elif (em is not None and context_on and ranks is not None and len(tests) > 1 and best_scores is not None
              and (alpha_merge is None or isinstance(alpha_merge, ModesMachine))):
            # more than one core test kept: the mode controller against the refined PPR, the
            # context controller where that is kept, or the machine made from the mode controller
            # (docs/ppr.md, "The mode controller"). Beside the context controller, as where one
            # test is proposed (context=False is the learner before both). Not against a merged
            # machine, the estimator of a memory that is a function of the history: on folds of
            # less data it is merged worse than on all of it (grid-flip at 1000 steps: a machine
            # at the oracle's RMSD lost five folds to the mode controller at 2.6 times it); the
            # machine made from the mode controller is learned on the folds as on the fifth.
            progress("the mode controller by EM")
            n_obs, n_act = split[1].n_observations, split[1].n_actions
            # free parameters: the context controller counted as a PPR at its cap of core tests
            # (context_core_tests; the PPR kept may have fewer), the mode controller's fewer than
            # those of any PPR of two or more core tests
            if keep_context:
                em_won = em_beats_choice(em, depth, lp, controller_fold_scores, free_parameters(
                    n_obs, n_act, ppr_rank=context_core_tests(data, self.max_context_parameters)))
            elif alpha_merge is not None:
                em_won = em_beats_choice(em, depth, best_scores, partial(machine_scores, key=alpha_merge),
                                         free_parameters(n_obs, n_act, machine_states=merged.sizes[alpha_merge]))
            else:
                em_won = em_beats_choice(em, depth, best_scores, ppr_of_fold(tests),
                                         free_parameters(n_obs, n_act, ppr_rank=len(tests)))
            if em_won:
                alpha_merge, keep_context, keep_em = None, False, True
        if (ranks is not None and len(tests) > 1 and alpha_merge is None and not keep_context and not keep_em
                and merged is not None and best_scores is not None):
            # the refined PPR the fifth chose over the machines (and the mode controller did not
            # replace): where the fifth is not sure, five folds judge it against the best machine,
            # since the PPR's rank was chosen on that same fifth (docs/ppr.md)
            alpha_merge = machine_over_ppr(data, depth, split, best_scores, merged, tests, self.max_history,
                                           self.refit_iterations, self.refine_iterations, refine_on)
        if (em is not None and not (one_test or counts_kept) and isinstance(alpha_merge, ModesMachine)
                and alpha_merge.n_modes == em.machine_modes):
            # the machine of the mode controller kept against the refined PPR: its number of modes
            # by five folds where the fifth is not sure of it against fewer (docs/ppr.md, "The
            # machine's number of modes over five folds")
            modes = em.modes_over_folds(self.max_core_tests)
            if modes != alpha_merge.n_modes:
                alpha_merge = ModesMachine(modes)
                merged.add(alpha_merge, em.machines[modes][0], split[1])  # scored on the fifth too (merge_scores_)
        if alpha_merge is not None and not (one_test or counts_kept):
            # a machine kept: of those of its size the fifth cannot tell from it, the best over
            # five folds (docs/ppr.md, "Machines of one size over five folds"); where the counts
            # are the model to beat, five folds judged every machine already
            alpha_merge = same_size_over_folds(data, depth, split, merged, alpha_merge)
        self.merge_alpha_ = alpha_merge
        if lp is not None:
            self.context_score_ = float((split[1].count * lp).sum())
        self.kept_ = ("context" if keep_context else "em" if keep_em else
                      "ppr" if alpha_merge is None else "machine")
        progress(f"the final fit on all episodes ({_KEPT_WORDS[self.kept_]})")
        if keep_context:
            self.merge_alpha_ = None
            context = ContextPPRLearner(max_core_tests=context_core_tests(data, self.max_context_parameters)).fit(data)
            model = context.model_
            self.context_first_steps_ = len(context.first_step_classes_)
            tests = [tuple(tuple(s) for s in t) for t in model.core_tests]
            initial, m_oa, m_oaq = model.initial, model.m_oa, model.m_oaq
            self.n_states_ = None
            self.pivots_ = []
        elif keep_em:
            model, self.n_states_ = em_controller(data, em.n_modes)
            self.n_modes_ = em.n_modes
            tests = [tuple(tuple(s) for s in t) for t in model.core_tests]
            initial, m_oa, m_oaq = model.initial, model.m_oa, model.m_oaq
            self.pivots_ = []
        elif alpha_merge is not None:
            machine = (alpha_merge.learn(data, tree) if isinstance(alpha_merge, ModesMachine)
                       else final_machine(tree, alpha_merge, merged.sizes[alpha_merge], data if em is not None else None))
            tests, initial, m_oa, m_oaq = machine_to_ppr(machine)
            tests = [tuple(t) for t in tests]
            self.n_states_ = machine.n_states
            self.pivots_ = []
        else:
            initial, m_oa, m_oaq = counting_parameters(tree, columns, self.max_history, self.refit_iterations)
            if iterations > 0:  # the likelihood refinement
                r = refine_from_two_starts(tree, columns, initial, m_oaq, self.max_history,
                                           self.refine_iterations)
                initial, m_oaq = r.initial, r.m_oaq
                m_oa = m_oaq[:, :, 0].copy()
                self.refine_iterations_ = r.iterations
                judged = ranks.models.get(len(tests)) if ranks is not None else None
                if judged is not None and _in_sample_worse(tree, judged, (initial, m_oaq)):
                    # the refit on all the episodes predicts them worse than the model the fifth
                    # judged, learned on four fifths of them, by more than one standard error: the
                    # refinement found a worse optimum (a PPR of 5 core tests on B -> C at 40
                    # repetitions: RMSD 0.41 against 0.22), so the judged model is kept
                    # (docs/ppr.md, "The held-out score")
                    initial, m_oaq = judged
                    m_oa = m_oaq[:, :, 0].copy()
                    self.judged_model_kept_ = True
            self.pivots_ = list(found.pivots[: len(tests)])
        self.tree_ = tree
        self.core_tests_ = [list(t) for t in tests]
        self.rank_ = len(tests)
        self.n_steps_ = tree.n_steps
        self.model_ = PPRModel(observations, actions, self.core_tests_, initial, m_oa, m_oaq)
        return self


def _in_group(progress: Callable[[str], None], group: str, stage: str) -> None:
    progress(f"{group}: {stage}")


#: How a stage report names what was kept (PPRLearner.kept_).
_KEPT_WORDS = {"context": "the context controller", "em": "the EM controller", "ppr": "the PPR",
               "machine": "the merged machine"}


def _in_sample_worse(tree: PrefixTree, judged, refit) -> bool:
    """Whether the PPR ``refit`` (initial, m_oaq) predicts the episodes of ``tree`` worse than
    ``judged`` by more than one standard error of the summed per-step difference of their
    held-out scores (the scores of the episodes themselves, here)."""
    def scores(initial, m_oaq):
        return held_out_scores(tree, initial, m_oaq[:, :, 0], m_oaq)

    return not within_one_se(tree.count, scores(*judged), scores(*refit))
