"""The docs name code that exists: every `learning.x.y`-style name written in backticks in the
README and docs/ resolves to a module attribute, and every backticked repository path is a file
or folder of the checkout. (A rename once left docs/paper-map.md naming a function that was
gone.)"""

from __future__ import annotations

import importlib
import re
from pathlib import Path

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


def test_every_dotted_name_in_the_docs_resolves():
    stale = [f"{doc}: `{name}`" for doc, name in _references(DOTTED) if not _resolves(name)]
    assert not stale, "the docs name code that does not exist: " + "; ".join(stale)


def test_a_stale_name_would_be_caught():
    assert not _resolves("learning.ppr_select.context_candidate")  # the name the rename left behind
    assert _resolves("learning.ppr_select.ContextCandidate")


def test_every_path_in_the_docs_exists():
    missing = [f"{doc}: `{path}`" for doc, path in _references(PATH) if not (ROOT / path.split("::")[0]).exists()]
    assert not missing, "the docs name paths that are not in the checkout: " + "; ".join(missing)
