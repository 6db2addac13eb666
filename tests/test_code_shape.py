"""The code-shape rules of issue #16, checked on the source itself so they cannot drift back:
no function under plot_train/ longer than 80 lines, and no call that passes more than 8 keyword
arguments read from a config object (a stage takes its config section instead)."""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "plot_train"
MAX_FUNCTION_LINES = 80
MAX_CONFIG_KEYWORDS = 8
# names a config object goes by in this code base (PlotConfig, its sections, the train config)
CONFIG_NAMES = {"config", "cfg", "conf", "plot_config", "settings", "section", "camera", "memory",
                "fusion", "outliers", "boxes", "grounding"}


def _root_name(node: ast.AST) -> str | None:
    while isinstance(node, ast.Attribute):
        node = node.value
    return node.id if isinstance(node, ast.Name) else None


def _modules():
    for path in sorted(PACKAGE.rglob("*.py")):
        yield path, ast.parse(path.read_text(), filename=str(path))


def test_no_function_longer_than_80_lines():
    long = [f"{p.relative_to(PACKAGE.parent)}:{n.lineno} {n.name} ({n.end_lineno - n.lineno + 1} lines)"
            for p, tree in _modules() for n in ast.walk(tree)
            if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef)) and n.end_lineno - n.lineno + 1 > MAX_FUNCTION_LINES]
    assert not long, "functions over 80 lines:\n" + "\n".join(long)


def test_no_call_unpacks_a_config_into_more_than_8_keywords():
    calls = []
    for p, tree in _modules():
        for n in ast.walk(tree):
            if not isinstance(n, ast.Call):
                continue
            k = sum(1 for kw in n.keywords
                    if isinstance(kw.value, ast.Attribute) and _root_name(kw.value) in CONFIG_NAMES)
            if k > MAX_CONFIG_KEYWORDS:
                calls.append(f"{p.relative_to(PACKAGE.parent)}:{n.lineno} ({k} config keywords)")
    assert not calls, "calls passing config fields one by one:\n" + "\n".join(calls)


def test_the_checks_see_a_long_function_and_a_config_spread(tmp_path):
    """The checkers themselves: a 81-line function and a 9-keyword config call are caught."""
    body = "\n".join(f"    x{i} = {i}" for i in range(80))
    src = f"def f():\n{body}\n\ncall(**{{}}, " + ", ".join(f"a{i}=cfg.a{i}" for i in range(9)) + ")\n"
    tree = ast.parse(src)
    fn = next(n for n in ast.walk(tree) if isinstance(n, ast.FunctionDef))
    assert fn.end_lineno - fn.lineno + 1 == 81
    call = next(n for n in ast.walk(tree) if isinstance(n, ast.Call) and getattr(n.func, "id", "") == "call")
    assert sum(1 for kw in call.keywords if kw.arg and _root_name(kw.value) in CONFIG_NAMES) == 9
