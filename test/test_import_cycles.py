"""No import cycle inside any package of the workspace (every import counts, also lazy ones).

The graph is read from the source with ``ast`` (modules of subpackages such as
``arm_supervisor.bag`` and ``arm_supervisor.msgtext`` included): absolute imports of the package
and relative ones, at module level or inside functions. A cycle names its modules in order.
(arm_dbm_model's sriv and sriv_reference once imported each other, one of the two lazily: the
import forms of that cycle are this test's negative controls.)
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src"
PACKAGES = ("arm_description", "arm_fem_model", "arm_dbm_model", "arm_daq_bridge", "arm_supervisor")


def _module(pkg_dir: Path, path: Path) -> str:
    parts = list(path.relative_to(pkg_dir.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def import_graph(pkg_dir: Path) -> dict[str, set[str]]:
    """Map each module (dotted name) to the modules of the same package it imports."""
    files = [p for p in pkg_dir.rglob("*.py") if "test" not in p.relative_to(pkg_dir).parts]
    mods = {_module(pkg_dir, p): p for p in files}
    graph: dict[str, set[str]] = {}
    for name, path in mods.items():
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        deps: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
            if isinstance(node, ast.ImportFrom):
                if node.level:
                    base = package.split(".")
                    base = base[: len(base) - (node.level - 1)]
                    target = ".".join([*base, *(node.module.split(".") if node.module else [])])
                else:
                    target = node.module or ""
                for alias in node.names:  # from x import y: y may be a module of x
                    deps.add(f"{target}.{alias.name}" if f"{target}.{alias.name}" in mods else target)
            elif isinstance(node, ast.Import):
                deps |= {a.name for a in node.names}
        graph[name] = {d for d in deps if d in mods and d != name and not name.startswith(d + ".")}
    return graph


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """Return a cycle ``[a, b, ..., a]`` of the graph, or None (depth-first search, colours)."""
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        stack.append(node)
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == 1:
                return [*stack[stack.index(nxt):], nxt]
            if nxt not in state:
                found = visit(nxt)
                if found:
                    return found
        stack.pop()
        state[node] = 2
        return None

    for node in sorted(graph):
        if node not in state:
            found = visit(node)
            if found:
                return found
    return None


@pytest.mark.parametrize("pkg", PACKAGES)
def test_no_import_cycle(pkg: str) -> None:
    graph = import_graph(SRC / pkg / pkg)
    assert len(graph) > 3, graph
    assert find_cycle(graph) is None, f"{pkg}: import cycle {' -> '.join(find_cycle(graph) or [])}"


def test_a_lazy_cycle_through_a_subpackage_is_found(tmp_path: Path) -> None:
    """Negative control: a cycle made of a module-level and a lazy import, one side in a subpackage."""
    pkg = tmp_path / "demo"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "sub" / "__init__.py").write_text("")
    (pkg / "a.py").write_text("from .sub import b\n")
    (pkg / "sub" / "b.py").write_text("def f():\n    from ..a import x\n")
    (pkg / "c.py").write_text("import demo.a\n")
    graph = import_graph(pkg)
    assert graph["demo.a"] == {"demo.sub.b"} and graph["demo.sub.b"] == {"demo.a"}
    assert graph["demo.c"] == {"demo.a"}
    assert find_cycle(graph) == ["demo.a", "demo.sub.b", "demo.a"]


def test_the_graph_sees_arm_dbm_models_lazy_and_package_imports() -> None:
    """The parser sees the imports that mattered (else an empty graph would pass)."""
    graph = import_graph(SRC / "arm_dbm_model" / "arm_dbm_model")

    def deps(mod: str) -> set[str]:
        return {d.removeprefix("arm_dbm_model.") for d in graph[f"arm_dbm_model.{mod}"]}

    assert {"sriv_common", "tf"} <= deps("sriv") and "sriv_reference" in deps("sriv")  # the lazy fallback
    assert deps("sriv_reference") == {"sriv_common", "tf"}
    assert {"identification_data", "sriv", "models_io"} <= deps("identification")
    assert "sriv_kernel" in deps("sriv_common")  # ``from . import sriv_kernel`` inside a function


def test_the_check_finds_cycles_of_every_import_form(tmp_path: Path) -> None:
    pkg = tmp_path / "arm_dbm_model"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "tf.py").write_text("import numpy as np\n")
    a, b, c = "arm_dbm_model.a", "arm_dbm_model.b", "arm_dbm_model.c"
    # the shape sriv <-> sriv_reference had: a top-level import one way, a lazy one back
    (pkg / "a.py").write_text("from .b import thing\nfrom .tf import x\n")
    (pkg / "b.py").write_text("def f():\n    from .a import other\n    return other\n")
    assert find_cycle(import_graph(pkg)) == [a, b, a]
    (pkg / "b.py").write_text("def f():\n    return 1\n")
    assert find_cycle(import_graph(pkg)) is None
    (pkg / "b.py").write_text("from .c import z\n")
    for back in ("from arm_dbm_model.a import y\n", "from arm_dbm_model import a\n",
                 "import arm_dbm_model.a\n", "from . import a\n", "def g():\n    from .a import y\n"):
        (pkg / "c.py").write_text(back)
        assert find_cycle(import_graph(pkg)) == [a, b, c, a], back
    (pkg / "c.py").write_text("import numpy\nfrom .tf import x\n")
    assert find_cycle(import_graph(pkg)) is None
