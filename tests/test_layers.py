"""The layers import only downward: ``testing`` over ``cli`` over ``ros.tools`` over ``ros.nodes`` over the rest of
``ros`` over ``report`` over ``bag`` over ``core`` over the package's base modules (docs/architecture.md). Every
``import`` of an ``ift_ros`` module counts, also one inside a function."""

from __future__ import annotations

import ast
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
