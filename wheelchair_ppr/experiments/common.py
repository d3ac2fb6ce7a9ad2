"""What every experiment shares: the ``Figure`` entry of the registry, plans, seeds, CSV rows.

Each figure is a set of independent trials, each trial one function call that returns CSV rows
``figure, method, size, trial, seed, metric, value`` (docs/spec.md, "Experiment CSVs"). Trials
draw only from ``numpy`` generators seeded by ``(figure, size, trial)``, so a trial gives the same
rows in any process and in any order.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from learning.baum_welch import BaumWelch
from learning.ppr_learn import PPRLearner
from learning.ppr_variants import ContextPPRLearner
from learning.reactive import ActionCounts, ReactivePolicy
from sim.teachers import obstacle_teacher
from sim.world import GridWorld, observation_names

Rows = list[dict]


@dataclass(frozen=True)
class Plan:
    """What a grid figure runs: training sizes and trials per size."""

    sizes: tuple[int, ...]
    trials: int

    def with_trials(self, trials: int | None) -> Plan:
        return self if trials is None else Plan(self.sizes, trials)


@dataclass(frozen=True)
class Figure:
    """One entry of the experiment registry: ``reproduce``, the results table and the tests walk it.

    ``tasks(plan)`` lists the independent trials of a plan (any picklable values); ``trial(task)``
    runs one and returns its CSV rows; ``cost(task)`` orders the pool (longest first); ``seed(task)``
    is the seed its rows carry (named when a trial fails); ``plot``
    draws the figure's rows to a PNG and ``table`` turns them into Markdown lines. A figure that
    reads another's runs (Figure 4 is the KL of Figure 3's) names it in ``runs_with`` and has no
    trials of its own.
    """

    key: str
    title: str
    full: object
    quick: object
    plot: Callable[[Rows, object], None]
    table: Callable[[Rows], list[str]]
    tasks: Callable[[object], Sequence] | None = None
    trial: Callable[[object], Rows] | None = None
    cost: Callable[[object], float] = lambda task: 1.0
    seed: Callable[[object], int | None] = lambda task: None
    runs_with: str | None = None
    plan_with_trials: Callable[[object, int | None], object] = lambda plan, trials: plan.with_trials(trials)

    @property
    def runner(self) -> str:
        """The key of the figure whose trials produce this figure's rows."""
        return self.runs_with or self.key


def grid_tasks(plan: Plan) -> list[tuple[int, int]]:
    """(size, trial) for every size and trial of a plan."""
    return [(size, trial) for size in plan.sizes for trial in range(plan.trials)]


def seed_of(figure: int, size: int, trial: int) -> int:
    """The seed written in the CSV: readable, and distinct for every (figure, size, trial)."""
    return figure * 10**7 + size * 100 + trial


def rng(seed: int, purpose: int) -> np.random.Generator:
    """Independent streams of one trial: 0 training data, 1 test data, 2 abnormal data, 3 learner."""
    return np.random.default_rng([seed, purpose])


@lru_cache(maxsize=1)
def default_world() -> GridWorld:
    return GridWorld()


def row(figure, method, size, trial, seed, metric, value) -> dict:
    return {"figure": figure, "method": method, "size": size, "trial": trial, "seed": seed,
            "metric": metric, "value": float(value) if value is not None else float("nan")}


#: 3 restarts: 1 to 30 restarts change the RMSD by under 0.001 (docs/fsc.md), and the figures
#: must fit their time budget.
FSC_OBSTACLE = {"n_states": 3, "n_restarts": 3}


def obstacle_learners(seed: int) -> dict:
    """name -> fit(EpisodeSet) -> PolicyModel, for the obstacle and anomaly figures."""
    return {
        "ppr": lambda d: PPRLearner().fit(d).model_,
        "ppr-eps0.9": lambda d: PPRLearner(epsilon=0.9).fit(d).model_,
        "ppr-svd": lambda d: PPRLearner(method="svd").fit(d).model_,
        "ppr-context": lambda d: ContextPPRLearner().fit(d).model_,
        "fsc": lambda d: BaumWelch(**FSC_OBSTACLE, seed=seed).fit(d).model_,
        "oracle": lambda d: ActionCounts().fit(d).model_,
    }


def teacher_models(world: GridWorld) -> tuple[ReactivePolicy, ReactivePolicy]:
    """The true normal and abnormal obstacle teachers as policy models (the anomaly yardstick)."""
    names, actions = observation_names("obstacle"), world.action_names
    return (ReactivePolicy(names, actions, obstacle_teacher(world).psi),
            ReactivePolicy(names, actions, obstacle_teacher(world, True).psi))
