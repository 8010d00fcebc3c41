"""The import graph of the packages (docs/design.md §2): layers import downward only, and no two
modules import each other, directly or around a loop; imports inside functions and under
``TYPE_CHECKING`` count. Inside ``studies`` the same holds for its roles: the framework, worlds and
zoo below the studies, tools and benchmarks, the Python API above them."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("dcil_opt", "solvers", "sims", "studies", "reports")
# What each package may import besides itself.
ALLOWED = {"dcil_opt": set(), "solvers": {"dcil_opt"}, "sims": {"dcil_opt"}, "reports": {"dcil_opt"},
           "studies": {"dcil_opt", "solvers", "sims", "reports"}}


def _modules() -> dict[str, tuple[Path, bool]]:
    modules = {}
    for package in PACKAGES:
        for path in (ROOT / package).rglob("*.py"):
            parts = list(path.relative_to(ROOT).with_suffix("").parts)
            is_package = parts[-1] == "__init__"
            modules[".".join(parts[:-1] if is_package else parts)] = (path, is_package)
    return modules


def import_graph() -> dict[str, set[str]]:
    """Module -> the project modules it imports (``from a import b`` counts ``a.b`` when that is a module)."""
    modules = _modules()

    def resolve(name: str) -> str | None:
        while name and name not in modules:
            name = name.rpartition(".")[0]
        return name or None

    graph: dict[str, set[str]] = {name: set() for name in modules}
    for name, (path, is_package) in modules.items():
        here = name if is_package else name.rpartition(".")[0]
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                targets = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    package = here
                    for _ in range(node.level - 1):
                        package = package.rpartition(".")[0]
                    base = f"{package}.{base}" if base else package
                targets = [base] + [f"{base}.{alias.name}" for alias in node.names]
            else:
                continue
            for target in targets:
                module = resolve(target) if target.split(".")[0] in PACKAGES else None
                if module is not None and module != name:
                    graph[name].add(module)
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    found: list[list[str]] = []

    def visit(node: str) -> None:
        index[node] = low[node] = len(index)
        stack.append(node)
        for successor in graph[node]:
            if successor not in index:
                visit(successor)
                low[node] = min(low[node], low[successor])
            elif successor in stack:
                low[node] = min(low[node], index[successor])
        if low[node] == index[node]:
            component = []
            while True:
                member = stack.pop()
                component.append(member)
                if member == node:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for node in sorted(graph):
        if node not in index:
            visit(node)
    return found


def test_the_cycle_finder_finds_a_planted_cycle():
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert cycles({"a": {"b"}, "b": set()}) == []


def test_no_module_imports_itself_around_a_loop():
    assert cycles(import_graph()) == []


def test_layers_import_downward_only():
    wrong = sorted(f"{module} imports {target}" for module, targets in import_graph().items() for target in targets
                   if target.split(".")[0] != module.split(".")[0]
                   and target.split(".")[0] not in ALLOWED[module.split(".")[0]])
    assert wrong == []


# Inside studies, layers by role: the framework, the worlds' suites and the model zoo are the base;
# the five studies, the tools and the benchmarks stand on it; the Python API is on top of them all.
STUDIES_LAYERS = (
    ("studies.framework", "studies.worlds", "studies.zoo"),
    ("studies.infeasible_start", "studies.loss_ablation", "studies.closed_loop", "studies.runtime", "studies.budget",
     "studies.tools", "studies.benchmarks"),
    ("studies.api",),
)


def _studies_layer(module: str) -> int | None:
    for layer, prefixes in enumerate(STUDIES_LAYERS):
        if any(module == prefix or module.startswith(prefix + ".") for prefix in prefixes):
            return layer
    return None


def test_every_studies_module_has_a_layer():
    assert sorted(name for name in _modules() if name.split(".")[0] == "studies" and name != "studies"
                  and _studies_layer(name) is None) == []


def test_studies_layers_import_downward_only():
    graph = import_graph()
    wrong = sorted(f"{module} imports {target}" for module, targets in graph.items() if module.split(".")[0] == "studies"
                   for target in targets if target.split(".")[0] == "studies"
                   and (_studies_layer(target) or 0) > (_studies_layer(module) or 0))
    assert wrong == []


# The parking world was added as the plug-in proof: outside its own modules only the registries
# (and the size benchmark, which sweeps every world's sizes) may name it.
PARKING_MODULES = {"dcil_opt.worlds.parking", "sims.parking", "sims.parking_suite", "studies.worlds.parking"}
REGISTRIES = {"dcil_opt.worlds", "dcil_opt.limits", "sims.worlds", "studies.worlds", "studies.tools.size_limits"}


def _names_in_code(path: Path) -> set[str]:
    """Identifiers, attribute names and string constants of a module, docstrings excepted."""
    tree = ast.parse(path.read_text())
    docstrings = {id(body[0].value) for node in ast.walk(tree)
                  if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef))
                  and (body := node.body) and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant)}
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Name):
            names.add(node.id)
        elif isinstance(node, ast.Attribute):
            names.add(node.attr)
        elif isinstance(node, ast.alias):
            names.add(node.name)
        elif isinstance(node, ast.Constant) and isinstance(node.value, str) and id(node) not in docstrings:
            names.add(node.value)
    return names


def test_the_third_world_is_named_only_by_its_own_modules_and_the_registries():
    naming = sorted(name for name, (path, _) in _modules().items()
                    if name not in PARKING_MODULES | REGISTRIES
                    and any("parking" in word.lower() for word in _names_in_code(path)))
    assert naming == []
