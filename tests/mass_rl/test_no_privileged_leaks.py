"""Ground truth may feed only code named oracle or ground truth (docs/design.md; static check).

In ``mass_rl``, every use of privileged simulator state must sit inside a
function or class whose name says ``oracle`` or ``ground_truth``. A use is:

- a string that says ``privileged`` (the key of the ground-truth observations),
  also one built from pieces (``"privi" + "leged"``, an f-string, ``"".join``),
  and a ``privileged=`` option;
- the simulator or world behind an env: ``.sim``, ``.world`` (or a
  ``.privileged...`` attribute), also by constant name through ``getattr``,
  ``hasattr``, ``setattr``, ``delattr`` or ``operator.attrgetter``;
- a reference to an oracle or ground-truth helper of the same module
  (``self._oracle_peek()``): the helper may read ground truth, so whoever
  calls it does too, unless that caller is a documented dispatch point
  (:data:`DISPATCH_POINTS`);
- a parameter or keyword argument named for an oracle or ground truth
  (``ground_truth=``) in code that is not: ground truth handed to the method.

This is a tripwire against slips, not a proof: code that tries to hide a leak
(a name computed at run time, a helper imported from another module) gets
past it. The structural guarantee is evaluate.py's: every configuration that
needs no ground truth runs on a simulator built with ``privileged=False``
(tests/test_evaluate_privileged.py).
"""

from __future__ import annotations

import ast
from collections.abc import Iterator, Mapping
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[2] / "mass_rl"
ALLOWED = ("oracle", "groundtruth")  # matched in names lower-cased, without underscores
SOURCES = sorted(PACKAGE.rglob("*.py"))
SCOPES = (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)
ENV_INTERNALS = ("sim", "world")  # attributes that reach behind an env's observations
ATTRIBUTE_PROBES = ("getattr", "hasattr", "setattr", "delattr", "attrgetter")

#: ``(module, caller, oracle helper) -> why``: the non-oracle code that may call an oracle
#: helper of its own module. Each is training or tooling that needs ground truth by design.
DISPATCH_POINTS: dict[tuple[str, str, str], str] = {
    ("search/env.py", "SemanticSearchEnv.__init__", "_with_ground_truth"): (
        "segmenter=None is the GT-segmentation configuration: its low-level env needs the "
        "privileged observations the ground-truth map reads"
    ),
    ("search/env.py", "SemanticSearchEnv._reset", "_oracle_changed_seen"): (
        "the search env's training reward (changed objects seen) is ground truth, as an env's "
        "reward is; the policy never observes it"
    ),
    ("search/env.py", "SemanticSearchEnv._step", "_oracle_changed_seen"): (
        "the same training reward, each step"
    ),
    ("search/dataset.py", "_collect_to_disk", "collect_oracle_episode"): (
        "behaviour cloning's dataset is the oracle's demonstrations, collected to disk"
    ),
    ("evaluation/show_map.py", "_run", "render_oracle_walkthrough_map"): (
        "the command line of the oracle walkthrough figure"
    ),
}


def privileged_uses(
    tree: ast.AST,
    *,
    module: str = "",
    dispatch: Mapping[tuple[str, str, str], str] = DISPATCH_POINTS,
) -> list[tuple[int, str]]:
    """``(line, what)`` of each privileged use outside an oracle/ground-truth scope.

    Args:
        tree: the module's AST (see :func:`_code_only`).
        module: keyword-only; its path under ``mass_rl`` (the key of ``dispatch``).
        dispatch: keyword-only; the oracle helpers non-oracle callers may use.
    """
    helpers = _oracle_helpers(tree)
    found = []
    for node, scope in _outside_oracle_code(tree):
        what = _privileged(node) or _ground_truth_parameter(node)
        helper = _helper_reference(node, helpers)
        if helper and (module, scope, helper) not in dispatch:
            what = f"the oracle helper {helper}"
        if what:
            found.append((node.lineno, what))
    return found


def helper_references(tree: ast.AST) -> set[tuple[str, str]]:
    """``(caller, helper)`` of each reference outside oracle code to an oracle helper."""
    helpers = _oracle_helpers(tree)
    return {
        (scope, helper)
        for node, scope in _outside_oracle_code(tree)
        if (helper := _helper_reference(node, helpers))
    }


def _outside_oracle_code(tree: ast.AST) -> Iterator[tuple[ast.AST, str]]:
    """Each node outside every oracle/ground-truth scope, with its scope's qualified name."""

    def visit(node: ast.AST, scopes: tuple[str, ...]) -> Iterator[tuple[ast.AST, str]]:
        if isinstance(node, SCOPES):
            scopes = (*scopes, node.name)
            if _allowed(node.name):  # everything inside may read ground truth
                return
        yield node, ".".join(scopes) or "<module>"
        for child in ast.iter_child_nodes(node):
            yield from visit(child, scopes)

    yield from visit(tree, ())


def _allowed(name: str) -> bool:
    """``oracle_goal``, ``ground_truth_map`` and ``GroundTruthSegmenter`` all qualify."""
    flat = name.lower().replace("_", "")
    return any(word in flat for word in ALLOWED)


def _oracle_helpers(tree: ast.AST) -> set[str]:
    """Names of the module's own oracle/ground-truth functions and methods.

    Classes are left out: a ``GroundTruthChange`` record in a signature reads nothing.
    """
    functions = (ast.FunctionDef, ast.AsyncFunctionDef)
    return {
        node.name for node in ast.walk(tree) if isinstance(node, functions) and _allowed(node.name)
    }


def _privileged(node: ast.AST) -> str | None:
    """What privileged state ``node`` itself reaches, if any (its children are visited apart)."""
    text = _folded(node)
    if text is not None and "privileged" in text:
        return "the 'privileged' key" if isinstance(node, ast.Constant) else f"a built {text!r}"
    if isinstance(node, ast.keyword) and node.arg == "privileged":
        return "privileged="
    if isinstance(node, ast.Attribute) and _env_internal(node.attr):
        return f".{node.attr}"
    return _attribute_probe(node)


def _folded(node: ast.AST) -> str | None:
    """The string a constant expression evaluates to: literals, ``+``, f-strings, ``join``.

    ``None`` for anything else, or a string with a part only known at run time.
    """
    if isinstance(node, ast.Constant):
        return node.value if isinstance(node.value, str) else None
    if isinstance(node, ast.BinOp) and isinstance(node.op, ast.Add):
        parts = [_folded(node.left), _folded(node.right)]
    elif isinstance(node, ast.JoinedStr):
        parts = [_folded(value) for value in node.values]
    elif isinstance(node, ast.FormattedValue):
        # A conversion (!r) or a format spec changes the text: only plain values fold.
        plain = node.conversion == -1 and node.format_spec is None
        parts = [_folded(node.value) if plain else None]
    elif _is_join(node):
        sep, items = _folded(node.func.value), [_folded(item) for item in node.args[0].elts]
        return None if sep is None or None in items else sep.join(items)
    else:
        return None
    return None if None in parts else "".join(parts)


def _is_join(node: ast.AST) -> bool:
    """``"sep".join([...])`` or ``"sep".join((...))`` with one literal list or tuple."""
    return (
        isinstance(node, ast.Call)
        and isinstance(node.func, ast.Attribute)
        and node.func.attr == "join"
        and len(node.args) == 1
        and isinstance(node.args[0], ast.List | ast.Tuple)
    )


def _env_internal(name: str) -> bool:
    """``sim``, ``world`` or a ``privileged...`` attribute: what lies behind an env."""
    return name in ENV_INTERNALS or "privileged" in name


def _attribute_probe(node: ast.AST) -> str | None:
    """``getattr(env, "sim")`` and kin: an env's internals by constant name."""
    if not isinstance(node, ast.Call):
        return None
    func = node.func
    name = func.id if isinstance(func, ast.Name) else getattr(func, "attr", None)
    if name not in ATTRIBUTE_PROBES:
        return None
    names = node.args if name == "attrgetter" else node.args[1:2]
    for arg in names:
        text = _folded(arg)
        if text is not None and any(_env_internal(part) for part in text.split(".")):
            return f"{name}(..., {text!r})"
    return None


def _helper_reference(node: ast.AST, helpers: set[str]) -> str | None:
    """The oracle helper ``node`` names (``peek`` or ``self.peek``), called or not."""
    if isinstance(node, ast.Name) and isinstance(node.ctx, ast.Load) and node.id in helpers:
        return node.id
    if isinstance(node, ast.Attribute) and node.attr in helpers:
        return node.attr
    return None


def _ground_truth_parameter(node: ast.AST) -> str | None:
    """A parameter or keyword argument named for ground truth (``ground_truth=``)."""
    if isinstance(node, ast.arg) and _allowed(node.arg):
        return f"the parameter {node.arg}"
    if isinstance(node, ast.keyword) and node.arg is not None and _allowed(node.arg):
        return f"the argument {node.arg}="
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


def _uses(source: str, **options) -> list[tuple[int, str]]:
    return privileged_uses(_code_only(source), **options)


def test_the_checker_catches_a_leak():
    assert _uses("def act(td):\n    return td['privileged', 'semantic']\n") == [
        (2, "the 'privileged' key")
    ]
    assert _uses("def oracle_goal(env):\n    return env.sim.world\n") == []
    assert _uses("class GroundTruthThing:\n    key = 'privileged'\n") == []


# The leaks planted in issue 20 that the first version of this check missed.
HELPER_LEAK = """
class Agent:
    def act(self, obs):
        return self._oracle_peek(obs)

    def _oracle_peek(self, obs):
        return self.env.sim.world.placements
"""


def test_a_call_to_an_oracle_helper_of_the_module_is_a_leak():
    assert _uses(HELPER_LEAK) == [(4, "the oracle helper _oracle_peek")]
    module_level = "def act(obs):\n    return ground_truth_of(obs)\n\ndef ground_truth_of(o): ...\n"
    assert _uses(module_level) == [(2, "the oracle helper ground_truth_of")]
    aliased = "def act(self):\n    peek = self._oracle_peek\n\ndef _oracle_peek(self): ...\n"
    assert _uses(aliased) == [(2, "the oracle helper _oracle_peek")]


def test_a_documented_dispatch_point_may_call_an_oracle_helper():
    dispatch = {("agent.py", "Agent.act", "_oracle_peek"): "why it is fine"}
    assert _uses(HELPER_LEAK, module="agent.py", dispatch=dispatch) == []
    assert _uses(HELPER_LEAK, module="other.py", dispatch=dispatch) != []


@pytest.mark.parametrize(
    "expression",
    [
        'obs["privi" + "leged"]',
        'obs[("pri" + "vi") + "leged", "semantic"]',
        "obs[f\"{'privi'}leged\"]",
        'obs["".join(["privi", "leged"])]',
        'obs["privileged_" + key]',
    ],
)
def test_a_built_privileged_key_is_a_leak(expression):
    assert _uses(f"def act(obs, key):\n    return {expression}\n"), expression


@pytest.mark.parametrize(
    "expression",
    [
        'getattr(vmap, "sim")',
        'getattr(env, "wor" + "ld", None)',
        'hasattr(env, "sim")',
        'operator.attrgetter("base_env.sim")(env)',
        "env.privileged_state",
    ],
)
def test_the_simulator_by_constant_name_is_a_leak(expression):
    assert _uses(f"def act(env, vmap):\n    return {expression}\n"), expression


def test_ground_truth_handed_to_the_method_is_a_leak():
    agent = "class MassAgent:\n    def __init__(self, *, ground_truth=None):\n        ...\n"
    assert _uses(agent) == [(2, "the parameter ground_truth")]
    caller = "def build(task):\n    return MassAgent(ground_truth=task.moved)\n"
    assert _uses(caller) == [(2, "the argument ground_truth=")]


def test_ordinary_strings_and_attributes_pass():
    fine = (
        "def act(self, obs, name):\n"
        "    label = 'simulator ' + name\n"
        "    return getattr(self, name), getattr(self, 'search'), obs['rgb'], self.simple\n"
    )
    assert _uses(fine) == []


@pytest.mark.parametrize("point", sorted(DISPATCH_POINTS), ids="::".join)
def test_every_dispatch_point_is_still_one(point):
    """A dispatch point whose call is gone must leave the list, so that it allows nothing else."""
    module, caller, helper = point
    tree = _code_only((PACKAGE / module).read_text())
    assert (caller, helper) in helper_references(tree), f"{point} calls no oracle helper now"


@pytest.mark.parametrize("path", SOURCES, ids=[str(p.relative_to(PACKAGE)) for p in SOURCES])
def test_no_privileged_use_outside_oracle_code(path):
    module = path.relative_to(PACKAGE).as_posix()
    leaks = privileged_uses(_code_only(path.read_text()), module=module)
    assert not leaks, f"{path.name}: privileged state outside oracle/ground-truth code: {leaks}"
