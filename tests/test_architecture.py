"""The import graph of the repository's packages, read from the source with
:mod:`ast` (nothing is imported): ``mol/`` has no import cycle and never
imports ``problems/``; ``problems/`` has no import cycle among its modules,
and among its packages the dependency goes one way (verification problems
build on the granular model, never the other way round); inside
``problems/granular`` the layers model <- app (the run path) <- studies <-
cli go one way (:data:`LAYERS`).

What counts as an import of module ``A`` by module ``B``: ``import A``,
``from A import x`` and ``from A.pkg import A`` in ``B``, relative or
absolute, at the top or inside a function (a lazy import is still a
dependency), and a string constant that is exactly ``A``'s dotted name (a
module loaded by name with :mod:`importlib`, as :data:`mol.METHODS` names
its backends).  Imports under ``if __name__ == "__main__":`` do not count:
they run only when the module is the program, which is then ``__main__``,
a module of its own.
"""
from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("mol", "problems")


def find_modules(root: Path, packages) -> dict[str, Path]:
    """Dotted module name -> source file, for every ``.py`` under ``packages``."""
    found = {}
    for package in packages:
        for path in sorted((root / package).rglob("*.py")):
            parts = list(path.relative_to(root).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            found[".".join(parts)] = path
    return found


def _known(name: str, modules) -> str | None:
    """``name`` or its nearest enclosing module among ``modules`` (``a.b.f``,
    a function ``f`` of module ``a.b``, is ``a.b``); None for another
    library."""
    while name and name not in modules:
        name = name.rpartition(".")[0]
    return name or None


def _targets(node, module: str, is_package: bool, modules) -> list[str]:
    if isinstance(node, ast.Import):
        return [alias.name for alias in node.names]
    if node.level:
        base = module.split(".") if is_package else module.split(".")[:-1]
        base = base[:len(base) - (node.level - 1)]
        prefix = ".".join(base + ([node.module] if node.module else []))
    else:
        prefix = node.module
    # ``from p import x``: x is a module of p, or a name defined in p.
    return [f"{prefix}.{alias.name}" if f"{prefix}.{alias.name}" in modules else prefix
            for alias in node.names]


def _is_main_guard(node) -> bool:
    return (isinstance(node, ast.If) and isinstance(node.test, ast.Compare)
            and isinstance(node.test.left, ast.Name) and node.test.left.id == "__name__")


def imports_of(module: str, path: Path, modules) -> set[str]:
    """The modules among ``modules`` that ``module`` imports (see the module
    docstring for what counts)."""
    tree = ast.parse(path.read_text(), filename=str(path))
    tree.body = [node for node in tree.body if not _is_main_guard(node)]
    is_package = path.name == "__init__.py"
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            names = _targets(node, module, is_package, modules)
        elif (isinstance(node, ast.Constant) and isinstance(node.value, str)
              and "." in node.value and node.value in modules):
            names = [node.value]
        else:
            continue
        found.update(n for n in (_known(name, modules) for name in names) if n)
    found.discard(module)
    return found


def import_graph(root: Path = ROOT, packages=PACKAGES) -> dict[str, set[str]]:
    """Module -> the modules it imports, over ``packages`` under ``root``."""
    modules = find_modules(root, packages)
    return {name: imports_of(name, path, modules) for name, path in modules.items()}


def restricted(graph, keep) -> dict[str, set[str]]:
    """The subgraph on the nodes for which ``keep(name)`` holds."""
    return {a: {b for b in deps if keep(b)} for a, deps in graph.items() if keep(a)}


def cycles(graph) -> list[list[str]]:
    """One cycle (``[a, b, ..., a]``) through each strongly connected
    component of more than one node; empty when ``graph`` is acyclic."""
    index, low, stack, on_stack, components = {}, {}, [], set(), []
    counter = 0
    for root in sorted(graph):
        if root in index:
            continue
        work = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = counter
        counter += 1
        stack.append(root)
        on_stack.add(root)
        while work:                        # Tarjan's algorithm, without recursion
            node, children = work[-1]
            child = next(children, None)
            if child is not None:
                if child not in index:
                    index[child] = low[child] = counter
                    counter += 1
                    stack.append(child)
                    on_stack.add(child)
                    work.append((child, iter(sorted(graph[child]))))
                elif child in on_stack:
                    low[node] = min(low[node], index[child])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[node])
            if low[node] == index[node]:
                component = []
                while True:
                    member = stack.pop()
                    on_stack.discard(member)
                    component.append(member)
                    if member == node:
                        break
                if len(component) > 1:
                    components.append(set(component))
    return [_cycle_in(graph, component) for component in components]


def _cycle_in(graph, component) -> list[str]:
    """A shortest cycle through the first node of ``component``."""
    start = min(component)
    paths = {start: [start]}
    frontier = [start]
    while frontier:
        following = []
        for node in frontier:
            for child in sorted(graph[node] & component):
                if child == start:
                    return paths[node] + [start]
                if child not in paths:
                    paths[child] = paths[node] + [child]
                    following.append(child)
        frontier = following
    raise AssertionError("a strongly connected component without a cycle")


def _in(package: str):
    return lambda name: name == package or name.startswith(package + ".")


def _described(found) -> str:
    return "; ".join(" -> ".join(cycle) for cycle in found)


GRAPH = import_graph()


def test_the_graph_sees_the_packages_and_their_lazy_imports():
    assert {"mol", "mol.solving", "mol.backends.base", "problems.granular.cli"} <= set(GRAPH)
    assert "mol.backends.cvode" in GRAPH["mol.solving"]           # by name, through METHODS
    assert "problems.granular.cli.study" in GRAPH["problems.granular.cli"]   # inside main()
    assert "mol.backends.base" in GRAPH["mol.backends.cvode"]   # relative


def test_mol_has_no_import_cycle():
    found = cycles(restricted(GRAPH, _in("mol")))
    assert not found, f"import cycles in mol/: {_described(found)}"


def test_mol_never_imports_problems():
    bad = sorted(f"{a} -> {b}" for a, deps in GRAPH.items() if _in("mol")(a)
                 for b in deps if _in("problems")(b))
    assert not bad, f"mol/ imports problems/: {'; '.join(bad)}"


def test_problems_has_no_import_cycle():
    found = cycles(restricted(GRAPH, _in("problems")))
    assert not found, f"import cycles in problems/: {_described(found)}"


def test_the_packages_of_problems_depend_one_way():
    def package(name):
        return ".".join(name.split(".")[:2])

    packages = {}
    for a, deps in restricted(GRAPH, _in("problems")).items():
        packages.setdefault(package(a), set()).update(package(b) for b in deps)
    for name, deps in packages.items():
        deps.discard(name)
    found = cycles(packages)
    assert not found, f"packages of problems/ import each other: {_described(found)}"
    granular = [f"{a} -> {b}" for a, deps in GRAPH.items() if _in("problems.granular")(a)
                for b in deps if _in("problems.verification")(b)]
    assert not granular, f"the model imports its verification problems: {'; '.join(granular)}"


#: The layers of ``problems.granular``, lowest first: a module may import its
#: own layer and the layers below it, never one above.  The shared helpers
#: (errors, atomic writes), the model (equations and discretisation), the run
#: path (configuration, runner, outputs), the studies, the command line (with
#: the program that runs it), and the package's front (its public names).
LAYERS = (("helpers", ("problems.granular.errors", "problems.granular.atomic")),
          ("model", ("problems.granular.model",)),
          ("app", ("problems.granular.app",)),
          ("studies", ("problems.granular.studies",)),
          ("cli", ("problems.granular.cli", "problems.granular.entry")),
          ("front", ("problems.granular",)))


def layer_of(name: str) -> int | None:
    """The index in :data:`LAYERS` of module ``name`` (the longest prefix
    that names it); None outside ``problems.granular``."""
    best, found = -1, None
    for index, (_, prefixes) in enumerate(LAYERS):
        for prefix in prefixes:
            if _in(prefix)(name) and len(prefix) > best:
                best, found = len(prefix), index
    return found


def back_imports(graph) -> list[str]:
    """Every import of ``graph`` from a layer into a higher one, as ``"a
    (layer) -> b (layer)"``."""
    bad = []
    for a, deps in sorted(graph.items()):
        la = layer_of(a)
        if la is None:
            continue
        for b in sorted(deps):
            lb = layer_of(b)
            if lb is not None and lb > la:
                bad.append(f"{a} ({LAYERS[la][0]}) -> {b} ({LAYERS[lb][0]})")
    return bad


def test_every_module_of_granular_is_in_a_layer():
    granular = [name for name in GRAPH if _in("problems.granular")(name)]
    assert granular and all(layer_of(name) is not None for name in granular)
    assert {LAYERS[layer_of(name)][0] for name in granular} == {name for name, _ in LAYERS}


def test_the_layers_of_granular_depend_one_way():
    """model <- app (run path) <- studies <- cli: no module imports a layer
    above its own (the model neither the application, the studies nor the
    command line; the run path neither the studies nor the command line; the
    studies not the command line), lazily or not."""
    bad = back_imports(GRAPH)
    assert not bad, f"imports against the layers model <- app <- studies <- cli: {'; '.join(bad)}"


def test_a_back_import_is_found(tmp_path):
    """The checker itself, on a copy of the package's layer folders: one
    module of each layer importing the next layer up, lazily, is refused."""
    root = tmp_path / "problems" / "granular"
    for folder in ("model", "app", "studies", "cli"):
        (root / folder).mkdir(parents=True)
        (root / folder / "__init__.py").write_text("")
    for path in (tmp_path / "problems" / "__init__.py", root / "__init__.py",
                 root / "errors.py", root / "entry.py"):
        path.write_text("")
    (root / "model" / "params.py").write_text("from ..errors import InputError\n")
    (root / "app" / "config.py").write_text("from ..model import params\n")
    (root / "studies" / "study.py").write_text("from ..app import config\n")
    (root / "cli" / "run.py").write_text("from ..studies import study\nfrom .. import entry\n")
    assert back_imports(import_graph(tmp_path, ("problems",))) == []
    (root / "model" / "params.py").write_text("def f():\n    from ..app import config\n")
    (root / "app" / "config.py").write_text("import problems.granular.studies.study\n")
    (root / "studies" / "study.py").write_text("from ..cli import run\n")
    assert back_imports(import_graph(tmp_path, ("problems",))) == [
        "problems.granular.app.config (app) -> problems.granular.studies.study (studies)",
        "problems.granular.model.params (model) -> problems.granular.app.config (app)",
        "problems.granular.studies.study (studies) -> problems.granular.cli.run (cli)"]


def test_a_cycle_is_found_however_it_is_imported(tmp_path):
    """The checker itself: a cycle through a relative import, a lazy import
    and a module named by a string is found; the main guard is not an
    import."""
    pkg = tmp_path / "pkg"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "sub" / "__init__.py").write_text("")
    (pkg / "a.py").write_text("from .sub import b\n")
    (pkg / "sub" / "b.py").write_text("def f():\n    from ..c import g\n")
    (pkg / "c.py").write_text("import importlib\nNAME = 'pkg.a'\n"
                              "if __name__ == '__main__':\n    import pkg.d\n")
    (pkg / "d.py").write_text("import pkg.c\n")
    graph = import_graph(tmp_path, ("pkg",))
    assert graph["pkg.c"] == {"pkg.a"}
    assert cycles(graph) == [["pkg.a", "pkg.sub.b", "pkg.c", "pkg.a"]]
    (pkg / "c.py").write_text("NAME = 'pkg.a is not a module name'\n")
    assert cycles(import_graph(tmp_path, ("pkg",))) == []
