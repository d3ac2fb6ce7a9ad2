"""The docs name code that exists: every `learning.x.y`-style name written in backticks in the
README and docs/ resolves to a module attribute, and every backticked repository path is a file
or folder of the checkout. (A rename once left docs/paper-map.md naming a function that was
gone.)"""

from __future__ import annotations

import importlib
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = sorted((ROOT / "docs").glob("*.md")) + [ROOT / "README.md"]
DOTTED = re.compile(r"`((?:learning|sim|wheelchair_ppr)(?:\.[A-Za-z_][A-Za-z0-9_]*)+)(?:\([^`]*\))?`")
PATH = re.compile(r"`((?:learning|sim|wheelchair_ppr|scripts|tests|docs|urdf)/[A-Za-z0-9_./-]+)`")


def _references(pattern: re.Pattern) -> list[tuple[str, str]]:
    return sorted({(doc.name, m.group(1)) for doc in DOCS for m in pattern.finditer(doc.read_text())})


def _resolves(name: str) -> bool:
    parts = name.split(".")
    for i in range(len(parts), 0, -1):  # the longest importable module, then attributes
        try:
            obj = importlib.import_module(".".join(parts[:i]))
        except ImportError:
            continue
        for attr in parts[i:]:
            if not hasattr(obj, attr):
                return False
            obj = getattr(obj, attr)
        return True
    return False


def test_the_docs_name_code():
    assert len(_references(DOTTED)) >= 50 and len(_references(PATH)) >= 100  # the patterns still match the docs


@pytest.mark.parametrize("doc, name", _references(DOTTED))
def test_a_dotted_name_in_the_docs_resolves(doc, name):
    assert _resolves(name), f"{doc} names `{name}`, which does not exist"


def test_a_stale_name_would_be_caught():
    assert not _resolves("learning.ppr_select.context_candidate")  # the name the rename left behind
    assert _resolves("learning.ppr_select.ContextCandidate")


@pytest.mark.parametrize("doc, path", _references(PATH))
def test_a_path_in_the_docs_exists(doc, path):
    assert (ROOT / path.split("::")[0]).exists(), f"{doc} names `{path}`, which is not in the checkout"
