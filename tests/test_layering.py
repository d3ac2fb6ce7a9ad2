"""The layers of the project (README, "Layout"): ``learning`` imports neither ``sim`` nor the
application layer and needs only numpy and scipy; ``sim`` never imports the application layer;
nothing imports the checkout-only ``scripts`` folder. Read from the source, so a lazy import
inside a function counts as much as one at the top."""

import ast
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
STDLIB = set(sys.stdlib_module_names)


def imported_modules(package: str) -> list[tuple[str, int, str]]:
    out = []
    for path in sorted((ROOT / package).rglob("*.py")):
        tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                out += [(str(path.relative_to(ROOT)), node.lineno, a.name.split(".")[0]) for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                out.append((str(path.relative_to(ROOT)), node.lineno, node.module.split(".")[0]))
    return out


def test_learning_needs_only_numpy_and_scipy():
    bad = [(f, n, m) for f, n, m in imported_modules("learning")
           if m not in STDLIB and m not in {"numpy", "scipy", "learning"}]
    assert bad == []


@pytest.mark.parametrize("package, forbidden", [("sim", {"wheelchair_ppr", "scripts"}),
                                                 ("learning", {"sim", "wheelchair_ppr", "scripts"}),
                                                 ("wheelchair_ppr", {"scripts"})])
def test_no_upward_imports(package, forbidden):
    bad = [(f, n, m) for f, n, m in imported_modules(package) if m in forbidden]
    assert bad == []


def test_the_wheel_installs_no_scripts_package():
    import tomllib

    config = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
    include = config["tool"]["setuptools"]["packages"]["find"]["include"]
    assert not any(p.split("*")[0].rstrip(".") == "scripts" for p in include)
    assert not (ROOT / "scripts" / "__init__.py").exists()


def test_no_file_refers_outside_the_repository():
    """A clone has no sibling folders: nothing may point at a folder beside the checkout, nor at
    the conventions file the project came from (docs/spec.md is the reference)."""
    bad = []
    for path in ROOT.rglob("*"):
        rel = path.relative_to(ROOT)
        if not path.is_file() or rel.parts[0] in {".git", ".venv", "demo-output", "results"} or \
                path.suffix in {".png", ".pyc"} or "egg-info" in str(rel) or ".cache" in str(rel):
            continue
        text = path.read_text(encoding="utf-8", errors="ignore")
        for token in ("../" + "shared", "SPEC" + ".md"):  # spelled apart: this file is read too
            if token in text:
                bad.append(f"{rel}: {token}")
    assert bad == []
