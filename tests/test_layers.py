"""The layers import only downward: ``testing`` over ``cli`` over ``ros.tools`` over ``ros.nodes`` over the rest of
``ros`` over ``report`` over ``bag`` over ``core`` over the package's base modules; inside the core, its rooms in
the order of :data:`CORE_LAYERS`; and no module imports itself back through others (docs/architecture.md). Every
``import`` of an ``ift_ros`` module counts, also one inside a function or under ``TYPE_CHECKING``."""

from __future__ import annotations

import ast
from collections.abc import Mapping
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "ift_ros"

LAYERS: tuple[tuple[str, ...], ...] = (
    ("ift_ros.testing",),
    ("ift_ros.cli",),
    ("ift_ros.ros.tools",),
    ("ift_ros.ros.nodes",),
    ("ift_ros.ros",),
    ("ift_ros.report",),
    ("ift_ros.bag",),
    ("ift_ros.core",),
    ("ift_ros.errors", "ift_ros.ros_env", "ift_ros.console", "ift_ros"),
)
"""From the top down; a module belongs to the first layer with a prefix of its name."""


def layer_of(module: str) -> int:
    for i, prefixes in enumerate(LAYERS):
        if any(module == p or module.startswith(p + ".") for p in prefixes):
            return i
    raise AssertionError(f"{module} is in no layer")


def module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imports_of(path: Path, name: str | None = None) -> list[tuple[int, str]]:
    """``(line, module)`` of every ``ift_ros`` import in ``path`` (module ``name``), relative imports resolved."""
    name = module_name(path) if name is None else name
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    out: list[tuple[int, str]] = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names if a.name.split(".")[0] == "ift_ros"]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                target = ".".join([*base, node.module] if node.module else base)
            else:
                target = node.module or ""
            if target.split(".")[0] == "ift_ros":
                out.append((node.lineno, target))
    return out


MODULES = sorted(PACKAGE.rglob("*.py"))


def test_every_module_has_a_layer() -> None:
    assert MODULES
    for path in MODULES:
        layer_of(module_name(path))


def upward(path: Path, name: str | None = None) -> list[str]:
    """The imports of ``path`` (module ``name``) from a layer above its own."""
    mine = layer_of(module_name(path) if name is None else name)
    return [f"line {line}: {target}" for line, target in imports_of(path, name) if layer_of(target) < mine]


@pytest.mark.parametrize("path", MODULES, ids=lambda p: str(p.relative_to(PACKAGE)))
def test_a_module_imports_only_its_own_layer_or_lower(path: Path) -> None:
    assert not upward(path), f"{module_name(path)} imports upward: {upward(path)}"


def test_the_check_sees_an_upward_import(tmp_path: Path) -> None:
    """The control: a core module that imports a node, directly or relatively and inside a function, is caught."""
    probe = tmp_path / "probe.py"
    probe.write_text(
        "from __future__ import annotations\n"
        "from ift_ros.core.model.lti import FloatArray\n"
        "def f() -> None:\n"
        "    from ift_ros.ros.nodes import tuner\n"
        "    from ..report import html\n"
    )
    assert upward(probe, "ift_ros.core.probe") == ["line 4: ift_ros.ros.nodes", "line 5: ift_ros.report"]


CORE_LAYERS: tuple[tuple[str, ...], ...] = (
    ("ift_ros.core.study",),
    ("ift_ros.core.scenario", "ift_ros.core.records", "ift_ros.core.recorded"),
    ("ift_ros.core.tune",),
    ("ift_ros.core.emulate.rig",),
    ("ift_ros.core.identify",),
    ("ift_ros.core.emulate",),
    ("ift_ros.core.model", "ift_ros.core.tune.feedforward"),
    ("ift_ros.core.declare",),
    ("ift_ros.core",),
)
"""The core's rooms from the top down; a module belongs to the layer of the longest prefix of its name (so
``emulate/rig.py``, which plans and runs an identification, sits above ``identify``, and ``tune/feedforward.py``,
the force the emulated loop applies, beside ``model``)."""


def core_layer_of(module: str) -> int:
    matches = [
        (len(p), i)
        for i, prefixes in enumerate(CORE_LAYERS)
        for p in prefixes
        if module == p or module.startswith(p + ".")
    ]
    if not matches:
        raise AssertionError(f"{module} is in no layer of the core")
    return max(matches)[1]


CORE_MODULES = [p for p in MODULES if module_name(p).startswith("ift_ros.core.") or module_name(p) == "ift_ros.core"]


def core_upward(path: Path, name: str | None = None) -> list[str]:
    """The imports of the core module ``path`` (module ``name``) from a room above its own."""
    mine = core_layer_of(module_name(path) if name is None else name)
    core = [(line, t) for line, t in imports_of(path, name) if t == "ift_ros.core" or t.startswith("ift_ros.core.")]
    return [f"line {line}: {target}" for line, target in core if core_layer_of(target) < mine]


@pytest.mark.parametrize("path", CORE_MODULES, ids=lambda p: str(p.relative_to(PACKAGE)))
def test_a_core_module_imports_only_its_own_room_or_lower(path: Path) -> None:
    assert not core_upward(path), f"{module_name(path)} imports upward: {core_upward(path)}"


def test_the_check_sees_an_upward_import_inside_the_core(tmp_path: Path) -> None:
    """The control: an emulation module that imports the tuning or the identification is caught; the force law
    filed under tune/ is not (its layer is model's)."""
    probe = tmp_path / "probe.py"
    probe.write_text(
        "from __future__ import annotations\n"
        "from ift_ros.core.tune.feedforward import feedforward_force\n"
        "from ift_ros.core.model.lti import FloatArray\n"
        "from ift_ros.core.tune.ift import ift_gradient\n"
        "from ..identify import frf\n"
    )
    assert core_upward(probe, "ift_ros.core.emulate.probe") == [
        "line 4: ift_ros.core.tune.ift",
        "line 5: ift_ros.core.identify",
    ]
    assert core_upward(probe, "ift_ros.core.emulate.rig") == ["line 4: ift_ros.core.tune.ift"]


def import_graph(modules: Mapping[str, Path]) -> dict[str, set[str]]:
    """Module -> the ``ift_ros`` modules it imports (``from package import module`` counts as the module)."""
    graph: dict[str, set[str]] = {}
    for name, path in modules.items():
        edges = set()
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.ImportFrom):
                target = from_target(node, path, name)
                inner = {f"{target}.{a.name}" for a in node.names} & set(modules)
                edges |= inner or {target}
            elif isinstance(node, ast.Import):
                edges |= {a.name for a in node.names}
        graph[name] = {e for e in edges if e in modules and e != name}
    return graph


def from_target(node: ast.ImportFrom, path: Path, name: str) -> str:
    """The module a ``from ... import`` statement in ``path`` (module ``name``) names, relative levels resolved."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    if not node.level:
        return node.module or ""
    base = package.split(".")[: len(package.split(".")) - node.level + 1]
    return ".".join([*base, node.module] if node.module else base)


def circles(graph: Mapping[str, set[str]]) -> list[list[str]]:
    """Every strongly connected set of more than one module (Tarjan), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            part = []
            while True:
                w = stack.pop()
                part.append(w)
                if w == v:
                    break
            if len(part) > 1:
                found.append(sorted(part))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def test_no_import_circle() -> None:
    graph = import_graph({module_name(p): p for p in MODULES})
    assert sum(len(e) for e in graph.values()) > 500  # the graph is read at all
    assert circles(graph) == []


def test_the_check_sees_a_type_only_circle(tmp_path: Path) -> None:
    """The control: two modules importing each other, one of them only for a type, are one circle."""
    (tmp_path / "a.py").write_text("from ift_ros.core.tune import b\n")
    (tmp_path / "b.py").write_text(
        "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from ift_ros.core.tune.a import X\n"
    )
    (tmp_path / "c.py").write_text("from ift_ros.core.tune.a import X\n")
    names = {f"ift_ros.core.tune.{n}": tmp_path / f"{n}.py" for n in "abc"}
    assert circles(import_graph(names)) == [["ift_ros.core.tune.a", "ift_ros.core.tune.b"]]
