"""No import cycle among arm_dbm_model's modules (every import counts, also the lazy ones in functions).

The graph is read from the source with ``ast``: ``from .x import y``, ``from . import x``,
``from arm_dbm_model.x import y``, ``from arm_dbm_model import x`` and ``import arm_dbm_model.x``
anywhere in a module (sriv and sriv_reference imported each other, one of the two lazily).
"""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "arm_dbm_model"


def import_graph(pkg_dir: Path) -> dict[str, set[str]]:
    """Map each module to the package modules it imports (self-imports left out)."""
    pkg = pkg_dir.name
    mods = {p.stem for p in pkg_dir.glob("*.py")}
    graph: dict[str, set[str]] = {}
    for path in sorted(pkg_dir.glob("*.py")):
        deps: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
            if isinstance(node, ast.ImportFrom):
                if node.level == 1 or node.module == pkg or (node.level == 0 and node.module
                                                             and node.module.startswith(pkg + ".")):
                    target = node.module if node.level == 1 else (node.module or "")[len(pkg) + 1:]
                    if target:
                        deps.add(target.split(".")[0])
                    else:  # from . import x / from pkg import x
                        deps |= {a.name for a in node.names}
            elif isinstance(node, ast.Import):
                deps |= {a.name.split(".")[1] for a in node.names if a.name.startswith(pkg + ".")}
        graph[path.stem] = {d for d in deps if d in mods and d != path.stem}
    return graph


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """Return a cycle ``[a, b, ..., a]`` of the graph, or None (depth-first search, colours)."""
    state: dict[str, int] = {}  # 1 on the stack, 2 done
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


def test_arm_dbm_model_has_no_import_cycle() -> None:
    graph = import_graph(PACKAGE)
    # the parser sees the package's imports (else an empty graph would pass)
    assert {"sriv_common", "tf"} <= graph["sriv"] and "sriv_reference" in graph["sriv"]  # the lazy fallback
    assert graph["sriv_reference"] == {"sriv_common", "tf"}
    assert {"identification_data", "sriv", "models_io"} <= graph["identification"]
    assert "sriv_kernel" in graph["sriv_common"]  # ``from . import sriv_kernel`` inside a function
    assert find_cycle(graph) is None, f"import cycle: {' -> '.join(find_cycle(graph) or [])}"


def test_the_check_finds_cycles_of_every_import_form(tmp_path: Path) -> None:
    pkg = tmp_path / "arm_dbm_model"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "tf.py").write_text("import numpy as np\n")
    # the shape sriv <-> sriv_reference had: a top-level import one way, a lazy one back
    (pkg / "a.py").write_text("from .b import thing\nfrom .tf import x\n")
    (pkg / "b.py").write_text("def f():\n    from .a import other\n    return other\n")
    assert find_cycle(import_graph(pkg)) == ["a", "b", "a"]
    (pkg / "b.py").write_text("def f():\n    return 1\n")
    assert find_cycle(import_graph(pkg)) is None
    (pkg / "b.py").write_text("from .c import z\n")
    for back in ("from arm_dbm_model.a import y\n", "from arm_dbm_model import a\n",
                 "import arm_dbm_model.a\n", "from . import a\n", "def g():\n    from .a import y\n"):
        (pkg / "c.py").write_text(back)
        assert find_cycle(import_graph(pkg)) == ["a", "b", "c", "a"], back
    (pkg / "c.py").write_text("import numpy\nfrom .tf import x\n")
    assert find_cycle(import_graph(pkg)) is None
