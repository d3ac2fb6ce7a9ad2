"""The family of teachers with memory (tests/support/memory_teachers.py): sampling, truth, oracle."""

from __future__ import annotations

import numpy as np
import pytest

from learning.metrics import evaluate
from tests.support.memory_teachers import FAMILY, BeliefPolicy, oracle, sample


@pytest.mark.parametrize("name", sorted(FAMILY))
def test_truth_is_the_teachers_filter_and_the_oracle_converges(name):
    teacher = FAMILY[name]()
    test = sample(teacher, 600, seed=1)
    truth = BeliefPolicy(test.data.observations, test.data.actions, teacher.pi, teacher.T, teacher.b0)
    assert evaluate(truth, test.data.episodes, test.distributions)["rmsd"] < 1e-12
    if name != "random-switch":  # a mode that is a function of the history: truth = pi at the mode
        for e, d, m in zip(test.data.episodes, test.distributions, test.modes):
            np.testing.assert_allclose(d, teacher.pi[m, e[:, 0]])
    errors = [evaluate(oracle(teacher, sample(teacher, n, seed=n)), test.data.episodes,
                       test.distributions)["rmsd"] for n in (1000, 30_000)]
    assert errors[1] < 0.5 * errors[0]


@pytest.mark.parametrize("name", ["flip", "two-back", "three-mode"])
def test_observation_frequencies_depend_on_the_policy(name):
    """The world's next place depends on the action: the teacher's modes perceive differently."""
    s = sample(FAMILY[name](), 30_000, seed=2)
    nxt = np.concatenate([e[1:, 0] for e in s.data.episodes])
    obs = np.concatenate([e[:-1, 0] for e in s.data.episodes])
    act = np.concatenate([e[:-1, 1] for e in s.data.episodes])
    gaps = []
    for o in range(s.data.n_observations):  # Pr(o' | o, a) for each action a
        freq = [np.bincount(nxt[(obs == o) & (act == a)], minlength=s.data.n_observations)
                / max(((obs == o) & (act == a)).sum(), 1) for a in range(3)]
        gaps.append(max(np.abs(freq[0] - f).max() for f in freq[1:]))
    assert max(gaps) > 0.1


def test_sampling_is_reproducible():
    a, b = (sample(FAMILY["random-switch"](), 1200, seed=7) for _ in range(2))
    assert all(np.array_equal(x, y) for x, y in zip(a.data.episodes, b.data.episodes))
    assert a.data.n_steps == 1200
