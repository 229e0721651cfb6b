"""The package's shape: imports flow one way, only the CLI prints, functions stay short."""

import ast
from pathlib import Path

PKG = Path(__file__).resolve().parents[1] / "semx"

# lower layers must not import these (the architecture's one-way flow)
LAYERS = {
    "base": {"config", "spec", "protocols", "registry", "errors", "seeding", "testing", "specdoc"},
    "top": {"cli", "training", "evaluation", "ablation"},
}


def modules():
    for path in PKG.rglob("*.py"):
        rel = path.relative_to(PKG).with_suffix("")
        yield ".".join(rel.parts), ast.parse(path.read_text(encoding="utf-8"))


def imported(tree):
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("semx."):
            yield node.module.split(".")[1]
        elif isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.startswith("semx."):
                    yield alias.name.split(".")[1]


def test_base_layer_imports_nothing_above_it():
    above = LAYERS["top"] | {"env", "agent", "rewards", "perception", "vlm", "scenes"}
    bad = []
    for name, tree in modules():
        if name.split(".")[0] in LAYERS["base"]:
            bad += [f"{name} imports semx.{m}" for m in imported(tree) if m in above]
    assert bad == []


def test_library_below_commands_does_not_import_the_cli():
    bad = []
    for name, tree in modules():
        top = name.split(".")[0]
        if top not in {"cli", "__main__"}:
            bad += [f"{name} imports semx.cli" for m in imported(tree) if m == "cli"]
    assert bad == []


def test_only_cli_and_report_print():
    allowed = {"cli", "evaluation.report", "__main__"}
    bad = []
    for name, tree in modules():
        if name.split(".")[0] in allowed or name in allowed:
            continue
        for node in ast.walk(tree):
            if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id == "print":
                bad.append(f"{name}:{node.lineno}")
            # a rich console's print, however the console is named (console.print, err_console.print)
            if (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and node.func.attr == "print"
                    and isinstance(node.func.value, ast.Name) and "console" in node.func.value.id.lower()):
                bad.append(f"{name}:{node.lineno}")
    assert bad == []


def test_train_and_eval_commands_do_not_import_each_other():
    trees = dict(modules())
    for a, b in (("cli.train_cmd", "cli.eval_cmd"), ("cli.eval_cmd", "cli.train_cmd")):
        text = (PKG / (a.replace(".", "/") + ".py")).read_text(encoding="utf-8")
        assert f"semx.{b}" not in text and "__import__" not in text, a
    assert trees


MAX_FUNCTION_LINES = 60
#: functions allowed over MAX_FUNCTION_LINES, each with a note in its code saying why: the list may only shrink
LONG_FUNCTIONS: set[str] = set()


def _functions(tree, prefix):
    for node in tree.body:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            yield f"{prefix}.{node.name}", node
        elif isinstance(node, ast.ClassDef):
            yield from _functions(node, f"{prefix}.{node.name}")


def test_no_new_function_is_longer_than_sixty_lines():
    long = set()
    for name, tree in modules():
        for qual, node in _functions(tree, name):
            if node.end_lineno - node.lineno + 1 > MAX_FUNCTION_LINES:
                long.add(qual)
    assert long - LONG_FUNCTIONS == set()
