"""The import graph keeps the layers (issue 18): ``svbrdf_base`` (errors, atomic writes) under
``ltcrender`` (the renderer) under ``reconstruct`` (data, network, training, capture) under ``cli``
(the commands), with ``benchmarks/`` scripts on top; no import cycles; ``kernels/`` OpenCL C only.

Every import is read from the source with ``ast``: ``import a.b``, ``from a import b``, relative
imports resolved against the importing module, and imports anywhere in a file (inside functions,
``if`` blocks, ``try``), so that a lazy import cannot hide a dependency. ``from p import x`` depends
on the module ``p.x`` where there is one, else on ``p``. Benchmarks are scripts run from their
folder, so they import each other by file name (``from bench_model import ...``).
"""

from __future__ import annotations

import ast
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("svbrdf_base", "ltcrender", "reconstruct", "cli")
SCRIPT_FOLDERS = ("benchmarks",)
# package -> the top-level names it must not import, anywhere in its source; no package imports a
# benchmark script either
FORBIDDEN = {
    "svbrdf_base": {"ltcrender", "reconstruct", "cli", "benchmarks", "tests"},
    "ltcrender": {"reconstruct", "cli", "benchmarks", "tests"},
    "reconstruct": {"cli", "benchmarks", "tests"},
    "cli": {"benchmarks", "tests"},
}


@dataclass(frozen=True)
class Module:
    path: Path
    is_init: bool  # a package's __init__.py
    package: str | None  # its top-level package; None for a script


@dataclass(frozen=True)
class Import:
    module: str  # the absolute module the statement names: `import a.b` -> a.b, `from .x import y` -> pkg.x
    name: str | None  # what `from module import name` takes from it; None for `import module`
    line: int


def find_modules(root: Path, packages=PACKAGES, script_folders=SCRIPT_FOLDERS) -> dict[str, Module]:
    """Dotted names of the modules inside ``packages``, file names of the scripts of ``script_folders``."""
    found = {}
    for package in packages:
        for path in sorted((root / package).rglob("*.py")):
            parts = path.relative_to(root).with_suffix("").parts
            is_init = parts[-1] == "__init__"
            found[".".join(parts[:-1] if is_init else parts)] = Module(path, is_init, package)
    for folder in script_folders:
        for path in sorted((root / folder).glob("*.py")):
            found[path.stem] = Module(path, False, None)
    return found


def imports(name: str, module: Module) -> list[Import]:
    """Every import statement of ``module`` (named ``name``), anywhere in the file, relative ones
    made absolute; ValueError for a relative import that leaves the top-level package."""
    package = name.split(".") if module.is_init else name.split(".")[:-1]
    found = []
    for node in ast.walk(ast.parse(module.path.read_text(encoding="utf-8"), filename=str(module.path))):
        if isinstance(node, ast.Import):
            found += [Import(alias.name, None, node.lineno) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                if node.level > len(package):
                    raise ValueError(f"{module.path}:{node.lineno}: relative import beyond the top-level package")
                base = ".".join(package[:len(package) - node.level + 1] + ([base] if base else []))
            found += [Import(base, None if alias.name == "*" else alias.name, node.lineno) for alias in node.names]
    return found


def import_graph(modules: dict[str, Module]) -> dict[str, set[str]]:
    """Module -> the modules of ``modules`` it depends on. ``from p import x`` depends on the module
    ``p.x`` where there is one, else on ``p`` (x is a name in p's namespace); any other name
    ``a.b.c`` on its longest prefix that is a module."""
    def resolve(dotted: str) -> str | None:
        parts = dotted.split(".")
        return next((".".join(parts[:i]) for i in range(len(parts), 0, -1) if ".".join(parts[:i]) in modules), None)

    graph = {}
    for name, module in modules.items():
        targets = set()
        for imp in imports(name, module):
            target = f"{imp.module}.{imp.name}" if imp.name and f"{imp.module}.{imp.name}" in modules else None
            targets.add(target or resolve(imp.module))
        graph[name] = targets - {None, name}
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """One cycle ``[a, b, ..., a]`` through each strongly connected component of more than one
    module (Tarjan's algorithm), the shortest from the component's first module back to it."""
    index, low, on_stack, stack, components = {}, {}, set(), [], []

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
            component = set()
            while v not in component:
                component.add(stack.pop())
            on_stack.difference_update(component)
            if len(component) > 1:
                components.append(component)

    for v in sorted(graph):
        if v not in index:
            visit(v)
    found = []
    for members in components:
        start = min(members)
        parent, frontier = {}, [start]
        while start not in parent:  # breadth first inside the component, back to start
            following = []
            for v in frontier:
                for w in sorted(graph[v] & members):
                    if w not in parent:
                        parent[w] = v
                        following.append(w)
            frontier = following
        path = [start]
        while len(path) == 1 or path[-1] != start:
            path.append(parent[path[-1]])
        found.append(path[::-1])
    return sorted(found)


def layer_violations(root: Path, packages=PACKAGES, script_folders=SCRIPT_FOLDERS,
                     forbidden=FORBIDDEN) -> list[str]:
    """Every breach of the layers under ``root``, one line each (empty when the house is in order)."""
    modules = find_modules(root, packages, script_folders)
    problems = []
    for name, module in sorted(modules.items()):
        if module.package is None:
            continue
        for imp in imports(name, module):
            top = imp.module.split(".")[0]
            where = f"{name} imports {imp.module} (line {imp.line}):"
            if top in forbidden.get(module.package, ()):
                problems.append(f"{where} {module.package} must not import {top}")
            elif top in modules and modules[top].package is None:
                problems.append(f"{where} a package must not import a benchmark script")
    problems += [f"import cycle: {' -> '.join(c)}" for c in cycles(import_graph(modules))]
    problems += [f"kernels/ holds Python: {p.relative_to(root)}" for p in sorted((root / "kernels").rglob("*.py"))
                 if p.name != "__init__.py"]
    return problems


# ------------------------------------------------------------------------ the project itself
def test_the_project_keeps_its_layers():
    assert layer_violations(ROOT) == []


def test_the_graph_sees_absolute_relative_and_lazy_imports():
    """The checker reads the real tree: a parser that found nothing would pass the test above."""
    graph = import_graph(find_modules(ROOT))
    assert "svbrdf_base.errors" in graph["ltcrender.tables"]  # absolute, at the top
    assert "reconstruct.camera" in graph["reconstruct.scene"]  # relative
    assert "reconstruct.procedural" in graph["reconstruct.training"]  # from . import procedural: the package
    assert "reconstruct.render_figure" in graph["cli.render_figure"]  # inside a function
    assert "reconstruct.patterns" in graph["bench_render"]  # a benchmark script, lazily
    assert "benchmarks_md" in graph["bench_render"]  # scripts import each other by file name
    assert "svbrdf_base.errors" in graph["svbrdf_base.fileio"]
    assert len(graph) > 60 and sum(map(len, graph.values())) > 200


# ---------------------------------------------------------------------- planted violations
def _tree(root: Path, files: dict[str, str]) -> Path:
    for name, source in files.items():
        path = root / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(source)
    return root


CLEAN = {
    "svbrdf_base/__init__.py": "",
    "svbrdf_base/errors.py": "class InputError(ValueError):\n    pass\n",
    "ltcrender/__init__.py": "from .render import render\n",
    "ltcrender/render.py": "from svbrdf_base.errors import InputError\n\ndef render():\n    from . import tables\n",
    "ltcrender/tables.py": "import numpy\n",
    "reconstruct/__init__.py": "",
    "reconstruct/scene.py": "import ltcrender\nfrom .camera import Camera\n",
    "reconstruct/camera.py": "from ltcrender.render import render\n",
    "cli/__init__.py": "",
    "cli/simulate.py": "def main():\n    from reconstruct.scene import simulate\n",
    "benchmarks/bench_a.py": "from bench_b import table\nfrom reconstruct import scene\n",
    "benchmarks/bench_b.py": "import cli.simulate\n",
    "kernels/__init__.py": "",
    "kernels/render.cl": "kernel void k() {}\n",
}


def test_a_clean_synthetic_tree_passes(tmp_path):
    root = _tree(tmp_path, CLEAN)
    assert layer_violations(root) == []
    graph = import_graph(find_modules(root))
    assert graph["ltcrender.render"] == {"svbrdf_base.errors", "ltcrender.tables"}
    assert graph["ltcrender"] == {"ltcrender.render"}
    assert graph["reconstruct.scene"] == {"ltcrender", "reconstruct.camera"}
    assert graph["bench_a"] == {"bench_b", "reconstruct.scene"}
    assert graph["bench_b"] == {"cli.simulate"}


@pytest.mark.parametrize("file, source, expected", [
    # in modules nothing imports, so that the planted import makes no cycle as well
    ("ltcrender/extra.py", "def f():\n    from reconstruct import scene\n",
     "ltcrender.extra imports reconstruct (line 2): ltcrender must not import reconstruct"),
    ("ltcrender/extra.py", "import cli.simulate\n", "ltcrender.extra imports cli.simulate (line 1): ltcrender"),
    ("ltcrender/__init__.py", "try:\n    import reconstruct.camera\nexcept ImportError:\n    pass\n",
     "ltcrender imports reconstruct.camera (line 2)"),
    ("reconstruct/extra.py", "if __name__ == '__main__':\n    from cli.simulate import main\n",
     "reconstruct.extra imports cli.simulate (line 2): reconstruct must not import cli"),
    ("reconstruct/extra.py", "import bench_b\n", "reconstruct.extra imports bench_b (line 1): a package must not"),
    ("cli/simulate.py", "from tests.helpers import x\n", "cli.simulate imports tests.helpers (line 1): cli"),
    ("svbrdf_base/extra.py", "from ltcrender import render\n", "svbrdf_base.extra imports ltcrender (line 1)"),
    ("svbrdf_base/__init__.py", "class A:\n    def f(self):\n        from reconstruct.camera import Camera\n",
     "svbrdf_base imports reconstruct.camera (line 3): svbrdf_base must not import reconstruct"),
    ("reconstruct/camera.py", "from . import scene\n",
     "import cycle: reconstruct.camera -> reconstruct.scene -> reconstruct.camera"),
    ("ltcrender/tables.py", "def f():\n    from .render import render\n",
     "import cycle: ltcrender.render -> ltcrender.tables -> ltcrender.render"),
    ("benchmarks/bench_b.py", "import bench_a\n", "import cycle: bench_a -> bench_b -> bench_a"),
    ("kernels/build.py", "", "kernels/ holds Python: kernels/build.py"),
    ("kernels/sub/gen.py", "", "kernels/ holds Python: kernels/sub/gen.py"),
])
def test_a_planted_violation_is_reported(tmp_path, file, source, expected):
    problems = layer_violations(_tree(tmp_path, {**CLEAN, file: source}))
    assert len(problems) == 1 and problems[0].startswith(expected), problems


def test_a_longer_cycle_is_reported_once_with_its_path(tmp_path):
    files = {**CLEAN, "reconstruct/a.py": "from . import b\n", "reconstruct/b.py": "from .c import x\n",
             "reconstruct/c.py": "def f():\n    import reconstruct.a\n", "reconstruct/d.py": "from .a import y\n"}
    assert layer_violations(_tree(tmp_path, files)) == [
        "import cycle: reconstruct.a -> reconstruct.b -> reconstruct.c -> reconstruct.a"]


def test_relative_imports_resolve_from_packages_and_modules(tmp_path):
    root = _tree(tmp_path, {"pkg/__init__.py": "from .model import Model\nfrom . import sub\n",
                            "pkg/model.py": "from .sub.deep import x\n",
                            "pkg/sub/__init__.py": "from ..model import Model\nfrom . import *\n",
                            "pkg/sub/deep.py": "from .. import model\nfrom ..sub import deep\n",
                            "pkg/bad.py": "from .. import other\n"})
    found = find_modules(root, ("pkg",), ())

    def named(name):
        return {(i.module, i.name) for i in imports(name, found[name])}

    assert named("pkg") == {("pkg.model", "Model"), ("pkg", "sub")}
    assert named("pkg.model") == {("pkg.sub.deep", "x")}
    assert named("pkg.sub") == {("pkg.model", "Model"), ("pkg.sub", None)}
    assert named("pkg.sub.deep") == {("pkg", "model"), ("pkg.sub", "deep")}
    graph = import_graph({k: v for k, v in found.items() if k != "pkg.bad"})
    assert graph == {"pkg": {"pkg.model", "pkg.sub"}, "pkg.model": {"pkg.sub.deep"}, "pkg.sub": {"pkg.model"},
                     "pkg.sub.deep": {"pkg.model"}}
    with pytest.raises(ValueError, match="beyond the top-level package"):
        imports("pkg.bad", found["pkg.bad"])


def test_an_upward_import_that_closes_a_circle_is_both_a_breach_and_a_cycle(tmp_path):
    """As reconstruct/scene.py's old ``python -m`` shim into cli/simulate_photo.py was."""
    files = {**CLEAN, "reconstruct/scene.py": "def main():\n    from cli.simulate import main\n"}
    assert layer_violations(_tree(tmp_path, files)) == [
        "reconstruct.scene imports cli.simulate (line 2): reconstruct must not import cli",
        "import cycle: cli.simulate -> reconstruct.scene -> cli.simulate"]
