"""The package's shape: imports only go down (no cycle), function-local bgr imports only where a comment says why,
and no library function below the CLI takes an argparse.Namespace. Built from the source with `ast`."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import bgr

ROOT = Path(bgr.__file__).resolve().parent.parent
# Installed package name -> folder in the repository (setup.py's package_dir).
FOLDERS = {"bgr": "bgr", "bgr.backends": "backends", "bgr.tasks": "tasks", "bgr.robots": "robots",
           "bgr.transfer": "transfer"}
# Why an import may stay inside a function: an optional engine or a heavy optional dependency, said in a comment
# on the import's line or the line above it. Inside the engine packages (bgr.backends.<engine>) every import
# waits for the engine anyway.
REASON = re.compile(r"#.*\b(optional|engine|EGL|OpenGL)", re.I)
ENGINE_PACKAGES = ("bgr.backends.mujoco", "bgr.backends.pybullet", "bgr.backends.sapien")


def modules() -> dict[str, Path]:
    """Every module of the installed package, by its dotted name."""
    found = {}
    for prefix, folder in FOLDERS.items():
        for path in (ROOT / folder).rglob("*.py"):
            parts = list(path.relative_to(ROOT / folder).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            found[".".join([prefix, *parts])] = path
    return found


def _imported(name: str, node: ast.AST, mods: dict[str, Path]) -> list[str]:
    """The bgr modules that import statement `node` in module `name` loads (parent packages of `name` left out)."""
    if isinstance(node, ast.Import):
        targets = [a.name for a in node.names]
    else:
        base = node.module or ""
        if node.level:
            pkg = name if mods[name].name == "__init__.py" else name.rpartition(".")[0]
            for _ in range(node.level - 1):
                pkg = pkg.rpartition(".")[0]
            base = f"{pkg}.{base}" if node.module else pkg
        targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in mods else base for a in node.names]
    out = []
    for target in targets:
        while target and target not in mods:
            target = target.rpartition(".")[0]
        if target and target != name and not name.startswith(target + "."):
            out.append(target)
    return out


def import_graph() -> tuple[dict[str, set[str]], list[tuple[str, int, str]]]:
    """(module -> modules it imports, [(module, line, source line) of each function-local bgr import])."""
    mods, graph, local = modules(), {}, []
    for name, path in mods.items():
        source = path.read_text()
        tree, lines = ast.parse(source), source.splitlines()
        inside = {id(n) for f in ast.walk(tree) if isinstance(f, (ast.FunctionDef, ast.AsyncFunctionDef))
                  for n in ast.walk(f) if n is not f}
        typing_only = {id(n) for i in ast.walk(tree) if isinstance(i, ast.If) and "TYPE_CHECKING" in ast.unparse(i.test)
                       for n in ast.walk(i)}
        for node in ast.walk(tree):
            if not isinstance(node, (ast.Import, ast.ImportFrom)) or id(node) in typing_only:
                continue
            targets = _imported(name, node, mods)
            graph.setdefault(name, set()).update(targets)
            if targets and id(node) in inside:
                above = lines[node.lineno - 2].strip() if node.lineno > 1 else ""
                text = " ".join(lines[node.lineno - 1:node.end_lineno])
                local.append((name, node.lineno, f"{above} {text}" if above.startswith("#") else text))
    return graph, local


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan)."""
    index, low, stack, on, found, counter = {}, {}, [], set(), [], [0]

    def visit(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in list(graph):
        if v not in index:
            visit(v)
    return found


def test_the_import_graph_has_no_cycle():
    graph, _ = import_graph()
    assert len(graph) > 100
    assert cycles(graph) == []


def test_the_library_never_imports_its_cli_or_its_experiments():
    graph, _ = import_graph()
    for name, targets in graph.items():
        if not name.startswith("bgr.cli"):
            assert not any(t.startswith("bgr.cli") for t in targets), name
        if not name.startswith(("bgr.cli", "bgr.experiments")):
            assert not any(t.startswith("bgr.experiments") for t in targets), name


def test_function_local_bgr_imports_say_why():
    _, local = import_graph()
    unexplained = [f"{name}:{line}: {text.strip()}" for name, line, text in local
                   if not REASON.search(text) and not name.startswith(ENGINE_PACKAGES)]
    assert unexplained == []


def test_no_library_function_takes_an_argparse_namespace():
    """Below bgr.cli, no parameter is annotated as an argparse Namespace, or named like one (args, ns, namespace)
    and read as one (`args.flag`)."""
    offenders = []
    for name, path in modules().items():
        if name.startswith("bgr.cli"):
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if not isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                continue
            read = {n.value.id for n in ast.walk(node) if isinstance(n, ast.Attribute) and isinstance(n.value, ast.Name)}
            for arg in node.args.posonlyargs + node.args.args + node.args.kwonlyargs:
                annotation = ast.unparse(arg.annotation) if arg.annotation is not None else ""
                if "Namespace" in annotation or (arg.arg in ("args", "ns", "namespace") and arg.arg in read):
                    offenders.append(f"{name}.{node.name}({arg.arg})")
    assert offenders == []


def _reach(graph: dict[str, set[str]], start: str) -> set[str]:
    """Every module that importing `start` loads (transitively)."""
    seen, todo = set(), [start]
    while todo:
        for w in graph.get(todo.pop(), ()):
            if w not in seen:
                seen.add(w)
                todo.append(w)
    return seen


def test_the_step_pipeline_only_reaches_down():
    """q_cmd and the grasp score flow env -> hand module -> arm module -> controller -> backend (docs/architecture.md):
    no stage imports a stage above it, and the task's terms import none of the stages, so none can call back up.
    (The backends share only the servo law of Eq. 5, bgr.control.pd, a pure function, with the control package.)"""
    graph, _ = import_graph()
    above = {   # module prefix -> the stages above it (or beside it) that it must never load
        "bgr.backends": ("bgr.control.lowlevel", "bgr.hand", "bgr.arm", "bgr.envs", "bgr.tasks", "bgr.learn"),
        "bgr.control.lowlevel": ("bgr.hand", "bgr.envs", "bgr.tasks", "bgr.backends", "bgr.learn"),
        "bgr.arm": ("bgr.hand", "bgr.control", "bgr.envs", "bgr.tasks", "bgr.backends", "bgr.learn"),
        "bgr.hand.module": ("bgr.arm", "bgr.control.lowlevel", "bgr.envs", "bgr.tasks", "bgr.backends", "bgr.learn"),
        "bgr.tasks.grasp_lift.observations": ("bgr.hand", "bgr.arm", "bgr.control", "bgr.envs", "bgr.backends"),
        "bgr.tasks.grasp_lift.rewards": ("bgr.hand", "bgr.arm", "bgr.control", "bgr.envs", "bgr.backends"),
        "bgr.tasks.grasp_lift.terminations": ("bgr.hand", "bgr.arm", "bgr.control", "bgr.envs", "bgr.backends"),
        "bgr.tasks.registry": ("bgr.hand", "bgr.arm", "bgr.control", "bgr.envs", "bgr.backends"),
    }
    checked, wrong = 0, []
    for name in graph:
        for prefix, banned in above.items():
            if name == prefix or name.startswith(prefix + "."):
                checked += 1
                wrong += [f"{name} -> {m}" for m in sorted(_reach(graph, name)) if m.startswith(banned)]
    assert checked > 20
    assert wrong == []


def test_the_architecture_trace_matches_the_source():
    """Every `file:line  source` row of docs/architecture.md's trace names a line that starts with that source."""
    rows = re.findall(r"^(\S+\.py):(\d+)\s+(.+?)\s+#", (ROOT / "docs" / "architecture.md").read_text(), re.M)
    assert len(rows) > 30
    wrong = []
    for path, line, text in rows:
        source = (ROOT / path).read_text().splitlines()
        n = int(line)
        if not (0 < n <= len(source) and source[n - 1].strip().startswith(text.strip())):
            wrong.append(f"{path}:{line}: expected {text.strip()!r}, found {source[n - 1].strip() if 0 < n <= len(source) else '(no line)'!r}")
    assert wrong == []
