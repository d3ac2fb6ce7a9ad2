"""``wheelchair-ppr inspect``: what a model file holds, in words."""

from __future__ import annotations

import argparse

import numpy as np

from learning.fsc import FSCModel
from learning.models import load_model
from learning.ppr import PPRModel

NAME = "inspect"
HELP = "print a model's core tests (or controller states), initial predictions and size"
#: The arguments naming files the command reads and writes (the rule for outputs, in cli.py).
INPUTS = ("model",)
OUTPUTS = ()


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("model", metavar="MODEL", help="a ppr-model (or fsc-model) file")


def run(args: argparse.Namespace) -> int:
    model = load_model(args.model)  # the one dispatch by format (a bad file is the user's mistake)
    lines = describe_ppr(model) if isinstance(model, PPRModel) else describe_fsc(model)
    print(f"{args.model}:")
    print("\n".join(lines))
    return 0


def describe_test(model: PPRModel, test) -> str:
    if not test:
        return "(empty test)"
    return " ".join(f"<{model.observations[o]}, {model.actions[a]}>" for o, a in test)


def _row(model, values: np.ndarray) -> str:
    return "  ".join(f"{name} {v:.3f}" for name, v in zip(model.actions, values))


def _initial_predictions(model) -> list[str]:
    width = max(len(o) for o in model.observations)
    lines = ["initial predictions Pr(a | empty history, o):"]
    for o, name in enumerate(model.observations):
        model.reset()
        lines.append(f"  {name:<{width}}  {_row(model, model.predict(o))}")
    model.reset()
    return lines


def describe_ppr(model: PPRModel) -> list[str]:
    n, n_obs, n_act = model.n_core_tests, model.n_observations, model.n_actions
    lines = [
        f"ppr-model: {n} core test{'s' if n != 1 else ''}, {n_obs} observations, {n_act} actions, "
        f"{n_obs * n_act * n * (n + 1)} parameters (m_oa {n_obs}x{n_act}x{n}, "
        f"m_oaq {n_obs}x{n_act}x{n}x{n})",
        "core tests, with Pr(q | empty history):",
    ]
    for i, (q, p) in enumerate(zip(model.core_tests, model.initial)):
        lines.append(f"  q{i}: {describe_test(model, q)}  {p:.4f}")
    return lines + _initial_predictions(model)


def describe_fsc(model: FSCModel) -> list[str]:
    k = model.n_states
    n_obs, n_act = model.n_observations, model.n_actions
    params = n_obs * k + k * n_act + k * n_act * n_obs * k
    lines = [
        f"fsc-model: {k} controller state{'s' if k != 1 else ''}, {n_obs} observations, "
        f"{n_act} actions, {params} parameters (initial {n_obs}x{k}, psi {k}x{n_act}, "
        f"eta {k}x{n_act}x{n_obs}x{k})",
        "Pr(a | state):",
    ]
    for s, row in enumerate(model.psi):
        lines.append(f"  s{s}: {_row(model, row)}")
    return lines + _initial_predictions(model)
