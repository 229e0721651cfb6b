"""The package's shape: imports flow one way, only the CLI prints, functions stay short."""

import ast
from pathlib import Path

PKG = Path(__file__).resolve().parents[2] / "semx"

# lower layers must not import these (the architecture's one-way flow)
LAYERS = {
    "base": {"config", "spec", "protocols", "registry", "errors", "seeding", "testing", "specdoc", "composition", "validation"},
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


# --------------------------------------------------------------------------------------------
# Import cycles: none in semx/, counting the imports inside functions
# --------------------------------------------------------------------------------------------


def _module_names() -> dict[str, Path]:
    """``{"semx.training.trainer": path}`` for every module of the package as the tree has it now."""
    out = {}
    for path in PKG.rglob("*.py"):
        parts = ("semx", *path.relative_to(PKG).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


def _import_nodes(node: ast.AST):
    """Every import under ``node``, module level or in a function, leaving out ``if TYPE_CHECKING:``
    blocks (their ``else:`` runs, so it counts)."""
    for child in ast.iter_child_nodes(node):
        if isinstance(child, (ast.Import, ast.ImportFrom)):
            yield child
        elif isinstance(child, ast.If) and _is_type_checking(child.test):
            for other in child.orelse:
                yield from _import_nodes(ast.Module(body=[other], type_ignores=[]))
        else:
            yield from _import_nodes(child)


def _imports_of(name: str, path: Path, known: dict[str, Path]) -> set[str]:
    """The semx modules ``name`` imports: ``from a.b import c`` is ``a.b.c`` where that is a module,
    else ``a.b``; relative imports resolved against the module's package."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found = set()
    for node in _import_nodes(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            targets = [alias.name for alias in node.names]
        else:
            base = node.module or ""
            if node.level:
                anchor = package.split(".")
                anchor = anchor[: len(anchor) - (node.level - 1)]
                base = ".".join([*anchor, base] if base else anchor)
            targets = [f"{base}.{alias.name}" if f"{base}.{alias.name}" in known else base for alias in node.names]
        for target in targets:
            # ``import a.b.c`` where only ``a.b`` is a module here (a name that moved): the nearest module
            while target and target not in known:
                target = target.rpartition(".")[0]
            if target and target != name:
                found.add(target)
    return found


def import_graph() -> dict[str, set[str]]:
    known = _module_names()
    return {name: _imports_of(name, path, known) for name, path in known.items()}


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """One cycle for each strongly connected group of modules (Tarjan's algorithm, then a path back)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    groups: list[set[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            group = set()
            while True:
                w = stack.pop()
                on_stack.discard(w)
                group.add(w)
                if w == v:
                    break
            if len(group) > 1:
                groups.append(group)

    for v in sorted(graph):
        if v not in index:
            visit(v)
    cycles = []
    for group in groups:
        start = min(group)
        # breadth-first from start back to start, inside the group: the shortest cycle through it
        paths = {w: [start, w] for w in sorted(graph[start] & group)}
        queue = list(paths)
        while start not in paths and queue:
            v = queue.pop(0)
            for w in sorted(graph[v] & group):
                if w not in paths:
                    paths[w] = [*paths[v], w]
                    queue.append(w)
        cycles.append(paths.get(start, sorted(group)))
    return cycles


def test_the_cycle_finder_shows_the_cycle():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c", "a"]]
    assert _cycles({"a": {"b"}, "b": set()}) == []


def test_no_import_cycles_in_semx():
    graph = import_graph()
    assert "semx.training" in graph and graph, "the graph covers the package"
    found = [" -> ".join(cycle) for cycle in _cycles(graph)]
    assert found == [], "import cycles (imports inside functions count):\n" + "\n".join(found)


# --------------------------------------------------------------------------------------------
# Sizes: a file or a class too long to hold one job
# --------------------------------------------------------------------------------------------

MAX_FILE_LINES = 500
MAX_CLASS_LINES = 300


def test_no_file_is_longer_than_five_hundred_lines():
    long = {}
    for path in PKG.rglob("*.py"):
        n = len(path.read_text(encoding="utf-8").splitlines())
        if n > MAX_FILE_LINES:
            long[str(path.relative_to(PKG.parent))] = n
    assert long == {}


def test_no_class_is_longer_than_three_hundred_lines():
    long = {}
    for name, tree in modules():
        for node in ast.walk(tree):
            if isinstance(node, ast.ClassDef) and node.end_lineno - node.lineno + 1 > MAX_CLASS_LINES:
                long[f"{name}.{node.name}"] = node.end_lineno - node.lineno + 1
    assert long == {}
