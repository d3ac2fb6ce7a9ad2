"""``wheelchair-ppr learn`` and ``wheelchair-ppr inspect``: outputs, errors, nothing written on failure."""

from __future__ import annotations

import argparse
import json

import numpy as np
import pytest

from learning.episodes import EpisodeSet, write_episodes
from learning.ppr import PPRModel
from wheelchair_ppr.cli import main
from wheelchair_ppr.commands import learn as cmd_learn

OBS = ["clear", "near", "ahead"]
ACTS = ["forward", "left", "right"]


def memory_episodes(steps: int = 6000, seed: int = 0) -> EpisodeSet:
    """A teacher that repeats its previous action with probability 0.8 (a second core test)."""
    rng = np.random.default_rng(seed)
    eps = []
    for _ in range(steps // 6):
        last = int(rng.integers(3))
        e = []
        for _ in range(6):
            o = int(rng.integers(3))
            a = last if rng.random() < 0.8 else int(rng.integers(3))
            e.append([o, a])
            last = a
        eps.append(np.array(e))
    return EpisodeSet(OBS, ACTS, eps)


@pytest.fixture
def episodes_file(tmp_path):
    path = tmp_path / "episodes.json"
    write_episodes(path, memory_episodes(3000))  # enough for a second core test (a default fit: about 5 s)
    return path


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture(scope="module")
def default_learn(tmp_path_factory):
    """`learn` with no option on the episodes of :func:`episodes_file`, run once for the tests
    that read what it wrote (a fit of about 5 s): the episodes file, the model file, the
    standard output and the learner the command fitted."""
    import contextlib
    import io

    from learning.ppr_learn import PPRLearner

    folder = tmp_path_factory.mktemp("default_learn")
    episodes, out = folder / "episodes.json", folder / "model.json"
    write_episodes(episodes, memory_episodes(3000))
    fitted = []
    real_fit = PPRLearner.fit

    def recording_fit(self, data, progress=None):
        fitted.append(self)
        return real_fit(self, data, progress)

    stdout = io.StringIO()
    with pytest.MonkeyPatch.context() as patch, contextlib.redirect_stdout(stdout):
        patch.setattr(PPRLearner, "fit", recording_fit)
        assert main(["learn", str(episodes), "--out", str(out)]) == 0
    (learner,) = fitted
    return episodes, out, stdout.getvalue(), learner


def _described_by_inspect(capsys, out, stdout) -> None:
    """``out``, the model `learn` wrote saying ``stdout``, is described by `inspect`."""
    assert out.exists() and "core test" in stdout
    model = PPRModel.load(out)
    assert model.n_core_tests >= 2
    code, stdout, _ = run(capsys, "inspect", out)
    assert code == 0
    assert "(empty test)" in stdout
    assert f"{model.n_core_tests} core tests" in stdout
    # the core tests in words, with observation and action names
    o, a = model.core_tests[1][0]
    assert f"<{OBS[o]}, {ACTS[a]}>" in stdout
    assert "initial predictions" in stdout and "parameters" in stdout


@pytest.mark.xdist_group("default_learn")
def test_learn_writes_a_model_that_inspect_describes(capsys, default_learn):
    _, out, stdout, _ = default_learn
    _described_by_inspect(capsys, out, stdout)


@pytest.mark.heavy
def test_learn_svd_writes_a_model_that_inspect_describes(tmp_path, capsys, episodes_file):
    out = tmp_path / "model.json"
    code, stdout, _ = run(capsys, "learn", episodes_file, "--out", out, "--method", "ppr-svd")
    assert code == 0
    _described_by_inspect(capsys, out, stdout)


def test_learn_options_reach_the_learner(tmp_path, capsys, episodes_file):
    out = tmp_path / "model.json"
    code, _, _ = run(capsys, "learn", episodes_file, "--out", out, "--epsilon", "0.999",
                     "--max-length", "1", "--seed", "3")
    assert code == 0
    model = PPRModel.load(out)
    assert all(len(q) <= 1 for q in model.core_tests)
    assert model.n_core_tests == 1  # no pivot reaches 0.999


@pytest.mark.xdist_group("default_learn")
def test_learned_model_file_predicts_like_the_learner(default_learn):
    """`learn` with no option fits the library's default learner, and its file predicts exactly
    what that learner's model predicts (one fit: the learner the command built is recorded)."""
    from learning.episodes import read_episodes
    from learning.ppr_learn import PPRLearner

    episodes_file, out, _, learner = default_learn
    default = PPRLearner()
    assert vars(learner).keys() >= vars(default).keys()
    assert {k: getattr(learner, k) for k in vars(default)} == vars(default)  # the constructor's defaults
    loaded = PPRModel.load(out)
    for e in read_episodes(episodes_file).episodes[:20]:
        assert np.array_equal(learner.model_.predict_episode(e), loaded.predict_episode(e))


def test_learn_says_which_candidate_the_held_out_episodes_chose(tmp_path, capsys):
    """The default keeps the context controller on E -> F at 20 repetitions (Figure 7's trial 0)
    and the EM controller on a teacher whose mode switches at random (1000 steps); `learn` says
    so, and says nothing of the kind where Algorithm 1's PPR is learned."""
    from sim.memory_teachers import FAMILY, sample
    from sim.rollout import pathfinding_protocol
    from wheelchair_ppr.experiments.common import default_world, rng, seed_of
    from wheelchair_ppr.experiments.pathfinding import pathfinding_setup, select

    path = tmp_path / "e-f.json"
    route = pathfinding_setup()[0]
    write_episodes(path, select(pathfinding_protocol(20, rng(seed_of(7, 20, 0), 0), default_world(), route).data, "E-F"))
    code, stdout, _ = run(capsys, "learn", path, "--out", tmp_path / "m.json")
    assert code == 0 and "(the context controller, chosen on held-out episodes)" in stdout
    code, stdout, _ = run(capsys, "learn", path, "--out", tmp_path / "a1.json", "--epsilon", "0.9")
    assert code == 0 and "chosen on held-out episodes" not in stdout
    path = tmp_path / "random-switch.json"  # one core test proposed, the EM controller confirmed
    write_episodes(path, sample(FAMILY["random-switch"](), 1000, seed=2000).data)
    code, stdout, _ = run(capsys, "learn", path, "--out", tmp_path / "em.json")
    assert code == 0 and "(a stochastic controller of 6 states learned by EM, chosen on held-out episodes)" in stdout


def test_learn_says_when_groups_of_episodes_were_learned_apart(tmp_path, capsys):
    """Two teachers over disjoint observations in one file: one model, a block per group."""
    from learning.episodes import EpisodeSet
    from sim.memory_teachers import FAMILY, sample

    a, b = (sample(FAMILY[n](), 600, seed=k).data for k, n in enumerate(("flip", "three-mode")))
    moved = [np.column_stack([e[:, 0] + 3, e[:, 1]]) for e in b.episodes]
    both = EpisodeSet(a.observations + [f"b-{o}" for o in b.observations], a.actions, a.episodes + moved)
    write_episodes(tmp_path / "both.json", both)
    code, stdout, _ = run(capsys, "learn", tmp_path / "both.json", "--out", tmp_path / "m.json")
    assert code == 0 and "(2 groups of episodes whose observations never meet, one block each: " in stdout


def test_learn_says_when_the_context_controller_split_by_first_steps(tmp_path, capsys):
    """The whole route at 20 repetitions (training seed 102): the A..E group keeps the context
    controller with one for each segment's first step, and learn says so."""
    path = tmp_path / "route.json"
    assert run(capsys, "rollout", "--task", "pathfinding", "--repetitions", "20", "--seed", "102",
               "--out", path)[0] == 0
    code, stdout, _ = run(capsys, "learn", path, "--out", tmp_path / "m.json")
    assert code == 0 and "one block each: the context controller, one for each of 4 first steps; " in stdout


BAD_EPISODES = [
    "",
    "{not json",
    json.dumps({"format": "ppr-model", "version": 1}),
    json.dumps({"format": "ppr-episodes", "version": 1, "observations": OBS, "actions": ACTS,
                "episodes": [[[0, 0], [5, 1]]]}),
    json.dumps({"format": "ppr-episodes", "version": 1, "observations": OBS, "actions": ACTS,
                "episodes": [[[0, 0], [1]]]}),
    json.dumps({"format": "ppr-episodes", "version": 1, "observations": OBS, "actions": ACTS,
                "episodes": [[]]}),  # no step at all
]


@pytest.mark.parametrize("text", BAD_EPISODES)
def test_malformed_episodes_exit_2_with_one_line_and_write_nothing(tmp_path, capsys, text):
    bad = tmp_path / "bad.json"
    bad.write_text(text)
    out = tmp_path / "model.json"
    code, stdout, err = run(capsys, "learn", bad, "--out", out)
    assert code == 2
    assert err.count("\n") == 1 and str(bad) in err
    assert not out.exists()
    assert list(tmp_path.iterdir()) == [bad]  # no temporary file left either


def test_failure_keeps_an_existing_model_untouched(tmp_path, capsys):
    out = tmp_path / "model.json"
    out.write_text("old")
    bad = tmp_path / "bad.json"
    bad.write_text("[]")
    assert run(capsys, "learn", bad, "--out", out)[0] == 2
    assert out.read_text() == "old"


@pytest.mark.parametrize("argv", [
    ["--epsilon", "0"], ["--epsilon", "2"], ["--epsilon", "x"], ["--max-length", "0"],
    ["--method", "nope"],
])
def test_bad_options_exit_2(tmp_path, capsys, episodes_file, argv):
    out = tmp_path / "model.json"
    with pytest.raises(SystemExit) as info:
        main(["learn", str(episodes_file), "--out", str(out), *argv])
    assert info.value.code == 2
    assert capsys.readouterr().err.count("\n") == 1
    assert not out.exists()


def test_missing_episodes_file_and_missing_output_folder(tmp_path, capsys):
    code, _, err = run(capsys, "learn", tmp_path / "none.json", "--out", tmp_path / "m.json")
    assert code == 2 and "no such file" in err
    with pytest.raises(SystemExit) as info:
        main(["learn", str(tmp_path / "none.json"), "--out", str(tmp_path / "no" / "m.json")])
    assert info.value.code == 2


def test_inspect_rejects_malformed_models_in_one_line(tmp_path, capsys):
    model = tmp_path / "m.json"
    for text in ("", json.dumps({"format": "ppr-model", "version": 1}),
                 json.dumps({"format": "something", "version": 1}), "[1, 2]"):
        model.write_text(text)
        code, _, err = run(capsys, "inspect", model)
        assert code == 2 and err.count("\n") == 1 and str(model) in err


def test_methods_registry_is_open_for_another_learner(tmp_path, capsys, episodes_file, monkeypatch):
    """A second developer adds a method with two entries; nothing else changes."""
    called = {}

    def add(parser: argparse.ArgumentParser) -> None:
        parser.add_argument("--states-test-only", type=int, default=2)

    def fit(args, data):
        called["states"] = args.states_test_only
        return cmd_learn.METHODS["ppr"](args, data)

    monkeypatch.setitem(cmd_learn.METHODS, "dummy", fit)
    monkeypatch.setattr(cmd_learn, "METHOD_ARGUMENTS", cmd_learn.METHOD_ARGUMENTS + [add])
    out = tmp_path / "model.json"
    code, _, _ = run(capsys, "learn", episodes_file, "--out", out, "--method", "dummy",
                     "--states-test-only", "5", "--epsilon", "0.9")  # Algorithm 1 alone: the registry is the test
    assert code == 0 and called == {"states": 5} and out.exists()


def test_inspect_reads_an_fsc_model_when_there_is_one(tmp_path, capsys, episodes_file):
    import learning.fsc as fsc
    if "fsc" not in cmd_learn.METHODS:
        pytest.skip("no fsc method yet")
    out = tmp_path / "fsc.json"
    code, _, _ = run(capsys, "learn", episodes_file, "--out", out, "--method", "fsc",
                     "--states", "2", "--restarts", "1", "--max-iter", "5")
    assert code == 0
    assert fsc.FSCModel.load(out).n_states == 2
    code, stdout, _ = run(capsys, "inspect", out)
    assert code == 0 and "2 controller states" in stdout and "initial predictions" in stdout


@pytest.mark.heavy
def test_learned_model_file_does_not_depend_on_the_blas_threads(tmp_path, capsys):
    """`learn` in a process whose BLAS may use two threads writes the bytes this one-thread process
    writes: the command line runs one BLAS thread whatever the machine. (Pathfinding at 3
    repetitions, seed 2: with two BLAS threads the unpinned command wrote another file.)"""
    import os
    import subprocess
    import sys

    data = tmp_path / "route.json"
    assert run(capsys, "rollout", "--task", "pathfinding", "--repetitions", "3", "--seed", "2",
               "--out", data)[0] == 0
    here, there = tmp_path / "here.json", tmp_path / "there.json"
    assert run(capsys, "learn", data, "--out", here)[0] == 0
    threads = {var: "2" for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")}
    done = subprocess.run([sys.executable, "-m", "wheelchair_ppr", "learn", str(data), "--out", str(there)],
                          env=os.environ | threads, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert here.read_bytes() == there.read_bytes()
