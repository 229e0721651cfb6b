"""The package's shape: imports flow one way, and only the CLI and the report writer print."""

import ast
from pathlib import Path

PKG = Path(__file__).resolve().parents[1] / "semx"

# lower layers must not import these (the architecture's one-way flow)
LAYERS = {
    "base": {"spec", "protocols", "registry", "errors", "seeding", "testing", "specdoc"},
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
    assert bad == []
