"""Load any policy model file by its ``format`` key."""

from __future__ import annotations

import os

from learning.errors import UserInputError
from learning.fileio import read_json
from learning.policy import PolicyModel


def load_model(path: str | os.PathLike) -> PolicyModel:
    """A ``ppr-model`` or ``fsc-model`` file as its policy model."""
    obj = read_json(path, ("ppr-model", "fsc-model"))
    fmt = obj.get("format") if isinstance(obj, dict) else None
    if fmt == "ppr-model":
        from learning.ppr import PPRModel

        return PPRModel.from_json(obj, path)
    if fmt == "fsc-model":
        from learning.fsc import FSCModel

        return FSCModel.from_json(obj, path)
    if fmt is None:
        raise UserInputError(f"{path}: not a model file (no \"format\" key; expected 'ppr-model' or 'fsc-model')")
    raise UserInputError(f"{path}: format is {fmt!r}, expected 'ppr-model' or 'fsc-model'")
