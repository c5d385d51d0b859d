"""Ground truth may feed only code named oracle or ground truth (docs/design.md; static check).

In ``mass_rl``, every use of privileged simulator state (a ``"privileged"`` key, a
``privileged=`` option, the simulator or world behind an env: ``.sim``, ``.world``)
must sit inside a function or class whose name says ``oracle`` or ``ground_truth``.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[2] / "mass_rl"
ALLOWED = ("oracle", "groundtruth")  # matched in names lower-cased, without underscores
SOURCES = sorted(PACKAGE.rglob("*.py"))


def privileged_uses(tree: ast.AST) -> list[tuple[int, str]]:
    """``(line, what)`` of each privileged use outside an oracle/ground-truth scope."""
    found = []

    def visit(node: ast.AST, scopes: tuple[str, ...]) -> None:
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
            scopes = (*scopes, node.name)
        what = _privileged(node)
        if what and not any(_allowed(scope) for scope in scopes):
            found.append((node.lineno, what))
        for child in ast.iter_child_nodes(node):
            visit(child, scopes)

    visit(tree, ())
    return found


def _allowed(name: str) -> bool:
    """``oracle_goal``, ``ground_truth_map`` and ``GroundTruthSegmenter`` all qualify."""
    flat = name.lower().replace("_", "")
    return any(word in flat for word in ALLOWED)


def _privileged(node: ast.AST) -> str | None:
    if isinstance(node, ast.Constant) and node.value == "privileged":
        return "the 'privileged' key"
    if isinstance(node, ast.keyword) and node.arg == "privileged":
        return "privileged="
    if isinstance(node, ast.Attribute) and node.attr in ("sim", "world"):
        return f".{node.attr}"
    return None


def _code_only(source: str) -> ast.AST:
    """The module's AST without docstrings (they may mention privileged keys)."""
    tree = ast.parse(source)
    for node in ast.walk(tree):
        body = getattr(node, "body", None)
        if isinstance(body, list) and body and isinstance(body[0], ast.Expr):
            if isinstance(body[0].value, ast.Constant) and isinstance(body[0].value.value, str):
                body[0] = ast.Pass()
    return tree


def test_the_checker_catches_a_leak():
    leaky = "def act(td):\n    return td['privileged', 'semantic']\n"
    assert privileged_uses(_code_only(leaky)) == [(2, "the 'privileged' key")]
    fine = "def oracle_goal(env):\n    return env.sim.world\n"
    assert privileged_uses(_code_only(fine)) == []
    named = "class GroundTruthThing:\n    key = 'privileged'\n"
    assert privileged_uses(_code_only(named)) == []


@pytest.mark.parametrize("path", SOURCES, ids=[str(p.relative_to(PACKAGE)) for p in SOURCES])
def test_no_privileged_use_outside_oracle_code(path):
    leaks = privileged_uses(_code_only(path.read_text()))
    assert not leaks, f"{path.name}: privileged state outside oracle/ground-truth code: {leaks}"
