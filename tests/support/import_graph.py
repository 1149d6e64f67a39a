"""The import graph of the project's packages, read from their source with ``ast`` (nothing is imported).

An import is any ``import`` or ``from ... import`` statement anywhere in a module (inside functions and under
``if TYPE_CHECKING:`` too), a literal ``importlib.import_module("...")`` or ``__import__("...")``, and a string in
a table (an element, key or value of a literal tuple, list, set or dict) that names a module of the tree: the
lazy-export ``_LAZY`` dicts, lists of subcommand modules; in a package's ``__init__`` such a string may also name
a submodule relative to the package.
Importing ``a.b.c`` imports the packages ``a`` and ``a.b`` too, unless the importer is inside them. An import is
*eager* when it runs as the module is imported: a statement or call outside functions and ``if TYPE_CHECKING:``.
"""

from __future__ import annotations

import ast
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

CORE = "apollo_blender_core"
ROS = "apollo_blender_ros"
BLENDER = f"{CORE}.blender"
SESSION = f"{CORE}.session"
ADDON = f"{CORE}.addon"
BPY_ONLY = (BLENDER, ADDON, f"{CORE}.prelude_bpy")  # the only core modules that may import these:
OUTSIDE_PURE = ("bpy", "mathutils", "rclpy")
# each layer imports only those before it
LAYERS = ("errors", "model", "urdd", "session", "planning", "blender", "render_farm", "cli", "addon")
IMPORT_CALLS = ("import_module", "__import__")


@dataclass(frozen=True)
class Import:
    importer: str
    target: str  # a module of the tree, or the dotted name of a module outside it
    path: Path  # relative to the root of the tree
    line: int
    eager: bool  # runs when the importer is imported

    def __str__(self) -> str:
        return f"{self.path}:{self.line}: {self.importer} imports {self.target}"


def within(module: str, package: str) -> bool:
    """``module`` is ``package`` or one of its submodules."""
    return module == package or module.startswith(package + ".")


def module_files(root: Path, packages: Iterable[str]) -> dict[str, Path]:
    """Dotted module name -> source file, for every ``.py`` file of ``packages`` under ``root``."""
    modules = {}
    for package in packages:
        for path in sorted((root / package).rglob("*.py")):
            parts = path.relative_to(root).with_suffix("").parts
            modules[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return modules


class ImportGraph:
    """Every import of every module of ``packages`` under ``root``."""

    def __init__(self, root: Path, packages: Iterable[str] = (CORE, ROS)) -> None:
        self.root = root
        self.packages = tuple(packages)
        self.modules = module_files(root, self.packages)
        self.imports = [imp for module in self.modules for imp in self._imports_of(module)]

    def edges(self) -> dict[str, dict[str, Import]]:
        """importer -> {imported module of the tree -> the first import of it}."""
        edges: dict[str, dict[str, Import]] = {module: {} for module in self.modules}
        for imp in self.imports:
            if imp.target in self.modules:
                edges[imp.importer].setdefault(imp.target, imp)
        return edges

    def _imports_of(self, module: str) -> Iterator[Import]:
        path = self.modules[module]
        seen = set()
        for name, line, eager in sorted(_imported_names(module, path, self.modules), key=lambda item: item[1]):
            for target in self._targets(module, name):
                if target != module and (target, eager) not in seen:
                    seen.add((target, eager))
                    yield Import(module, target, path.relative_to(self.root), line, eager)

    def _targets(self, importer: str, name: str) -> list[str]:
        """The modules that importing ``name`` runs: for a name of the tree its module and the packages above it
        (except those holding the importer); outside the tree the name itself."""
        if not any(within(name, package) for package in self.packages):
            return [name]
        while name not in self.modules and "." in name:  # ``pkg.missing`` or a name imported as a module
            name = name.rpartition(".")[0]
        parts = name.split(".")
        above = [".".join(parts[:i]) for i in range(1, len(parts))]
        return [*(p for p in above if p in self.modules and not within(importer, p)), name]


def _imported_names(module: str, path: Path, modules: dict[str, Path]) -> Iterator[tuple[str, int, bool]]:
    """(absolute dotted name, line, eager) of everything ``module`` imports, by statement, call or string."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    in_tables = {id(item) for node in ast.walk(tree) for item in _table_items(node)}
    deferred = {id(inner) for node in ast.walk(tree) if _defers(node) for inner in ast.walk(node)}
    for node in ast.walk(tree):
        eager = id(node) not in deferred
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield alias.name, node.lineno, eager
        elif isinstance(node, ast.ImportFrom):
            base = _absolute(node.module or "", node.level, package)
            submodules = [f"{base}.{alias.name}" for alias in node.names if f"{base}.{alias.name}" in modules]
            # ``from pkg import submodule`` needs the submodule; ``from pkg import name`` needs pkg itself
            yield from ((name, node.lineno, eager) for name in submodules or [base])
            if len(submodules) < len(node.names) and submodules:
                yield base, node.lineno, eager
        elif isinstance(node, ast.Call) and _call_name(node.func) in IMPORT_CALLS:
            first = node.args[0] if node.args else None
            if isinstance(first, ast.Constant) and isinstance(first.value, str):
                yield first.value, node.lineno, eager
        elif isinstance(node, ast.Constant) and isinstance(node.value, str) and id(node) in in_tables:
            for name in (node.value, f"{module}.{node.value}" if path.name == "__init__.py" else None):
                if name in modules:
                    yield name, node.lineno, False  # a name in a table is imported when it is asked for


def _defers(node: ast.AST) -> bool:
    """``node``'s body runs later than its module, if at all: a function, or ``if TYPE_CHECKING:``."""
    if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)):
        return True
    return isinstance(node, ast.If) and _call_name(node.test) == "TYPE_CHECKING"


def _absolute(name: str, level: int, package: str) -> str:
    """The absolute name of ``from <level dots><name> import ...`` written in ``package``."""
    if level == 0:
        return name
    base = package.split(".")[: len(package.split(".")) - (level - 1)]
    return ".".join([*base, name] if name else base)


def _table_items(node: ast.AST) -> list[ast.expr | None]:
    if isinstance(node, (ast.Tuple, ast.List, ast.Set)):
        return list(node.elts)
    return [*node.keys, *node.values] if isinstance(node, ast.Dict) else []


def _call_name(func: ast.expr) -> str | None:
    """The last part of a name or attribute (``importlib.import_module`` -> ``import_module``)."""
    return func.attr if isinstance(func, ast.Attribute) else func.id if isinstance(func, ast.Name) else None


def layer_of(module: str) -> int | None:
    """The index in ``LAYERS`` of the core layer holding ``module`` (None: a facade, or outside the core)."""
    parts = module.split(".")
    return LAYERS.index(parts[1]) if parts[0] == CORE and len(parts) > 1 and parts[1] in LAYERS else None


def layer_violations(graph: ImportGraph) -> list[str]:
    """The imports that break the layering: pure core code importing bpy, mathutils or rclpy; the core importing
    the ROS side; the Blender layer importing the session package; a layer importing one above it; pure code
    importing the Blender layer eagerly (bpy would load with it). One line per import statement and rule."""
    problems: dict[tuple[Path, int, str], Import] = {}  # per statement and rule, its most specific import
    for imp in graph.imports:
        if not within(imp.importer, CORE):
            continue
        importer_layer, target_layer = layer_of(imp.importer), layer_of(imp.target)
        pure = not any(within(imp.importer, allowed) for allowed in BPY_ONLY)
        broken = [
            (importer_layer is not None and target_layer is not None and target_layer > importer_layer,
             f"the layers are {' -> '.join(LAYERS)}: each imports only those before it"),
            (pure and imp.target.split(".")[0] in OUTSIDE_PURE, f"pure code never imports {', '.join(OUTSIDE_PURE)}"),
            (pure and imp.eager and any(within(imp.target, bpy_only) for bpy_only in BPY_ONLY),
             "pure code imports the Blender layer only inside functions: bpy loads with it"),
            (within(imp.target, ROS), f"the core never imports {ROS}"),
            (within(imp.importer, BLENDER) and within(imp.target, SESSION),
             f"the Blender layer never imports {SESSION}"),
        ]
        for rule in (rule for is_broken, rule in broken if is_broken):
            known = problems.get((imp.path, imp.line, rule))
            if known is None or len(imp.target) > len(known.target):
                problems[imp.path, imp.line, rule] = imp
    return [f"{imp} ({rule})" for (_, _, rule), imp in problems.items()]


def import_cycles(graph: ImportGraph) -> list[str]:
    """One line per group of modules that import each other in a circle: the group, and one such circle with
    the place of each import in it."""
    return _cycles(graph.edges(), "modules", lambda imp: f"{imp.path}:{imp.line}")


def package_of(module: str) -> str:
    """The unit that package cycles are counted between: a top-level subpackage or module of a package
    (``apollo_blender_core.blender``, ``apollo_blender_core.replay``), or the package itself."""
    return ".".join(module.split(".")[:2])


def package_cycles(graph: ImportGraph) -> list[str]:
    """One line per group of packages (see :func:`package_of`) that import each other in a circle (even
    where no module cycle exists): the group, and one circle with the module import behind each step."""
    module_edges = graph.edges()
    edges: dict[str, dict[str, Import]] = {package_of(module): {} for module in module_edges}
    for importer, targets in module_edges.items():
        for target, imp in sorted(targets.items()):
            if package_of(target) != package_of(importer):
                edges[package_of(importer)].setdefault(package_of(target), imp)
    return _cycles(edges, "packages", str)


def _cycles(edges: dict[str, dict[str, Import]], kind: str, place: Callable[[Import], str]) -> list[str]:
    """One line per group of ``edges``' nodes (``kind``) in a circle, with one circle and the ``place`` of each
    import in it."""
    lines = []
    for group in _strongly_connected(edges):
        if len(group) < 2:
            continue
        start = min(group)
        circle = _shortest_circle(start, edges, set(group))
        steps = " -> ".join([*(node for node, _ in circle), start])
        places = ", ".join(place(imp) for _, imp in circle)
        lines.append(f"{len(group)} {kind} in a cycle {sorted(group)}; e.g. {steps} ({places})")
    return lines


def _strongly_connected(edges: dict[str, dict[str, Import]]) -> list[list[str]]:
    """Tarjan's strongly connected components, iteratively (no recursion limit)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    groups = []
    for start in sorted(edges):
        if start in index:
            continue
        work = [(start, iter(sorted(edges[start])))]
        index[start] = low[start] = len(index)
        stack.append(start)
        on_stack.add(start)
        while work:
            node, children = work[-1]
            child = next(children, None)
            if child is not None:
                if child not in index:
                    index[child] = low[child] = len(index)
                    stack.append(child)
                    on_stack.add(child)
                    work.append((child, iter(sorted(edges[child]))))
                elif child in on_stack:
                    low[node] = min(low[node], index[child])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[node])
            if low[node] == index[node]:
                group: list[str] = []
                while not group or group[-1] != node:
                    group.append(stack.pop())
                    on_stack.discard(group[-1])
                groups.append(group)
    return groups


def _shortest_circle(start: str, edges: dict[str, dict[str, Import]], group: set[str]) -> list[tuple[str, Import]]:
    """The steps (node, the import that leaves it) of a shortest path from ``start`` back to itself inside
    ``group`` (breadth first)."""
    came_by: dict[str, tuple[str, Import]] = {}
    frontier = [start]
    while frontier:
        following = []
        for node in frontier:
            for target, imp in sorted(edges[node].items()):
                if target not in group or target in came_by:
                    continue
                came_by[target] = (node, imp)
                if target == start:
                    path = [came_by[start]]
                    while path[0][0] != start:
                        path.insert(0, came_by[path[0][0]])
                    return path
                following.append(target)
        frontier = following
    raise AssertionError(f"{start} is in a cycle but no path leads back to it")
