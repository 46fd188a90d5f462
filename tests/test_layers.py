"""The layer contract: no module imports a layer above its own, and estimators never imports testbed.

Every import statement of every module (lazy ones inside functions included) is read with
``ast``; an import of ``testbed.X`` from a module of a lower layer fails the test with the
module and line.
"""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

#: Lowest first; modules on one row may not import each other's rows above.
LAYERS = [
    {"testbed.geometry", "testbed.outputs"},
    {"testbed.config"},
    {"testbed.physics"},
    {"testbed.planning", "testbed.control"},
    {"testbed.run"},
    {"testbed.recording"},
    {"testbed.analysis"},
    {"testbed.campaign"},
    {"testbed.cli", "testbed.benchmark", "testbed.__main__"},
]


def layer_of(module: str) -> int | None:
    for i, names in enumerate(LAYERS):
        if any(module == n or module.startswith(n + ".") for n in names):
            return i
    return None


def module_name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imports(path: Path):
    tree = ast.parse(path.read_text(), filename=str(path))
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield alias.name, node.lineno
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            yield node.module, node.lineno
            for alias in node.names:  # "from testbed import planning" imports testbed.planning
                yield f"{node.module}.{alias.name}", node.lineno


def modules(package: str):
    return sorted((ROOT / package).rglob("*.py"))


def test_every_testbed_module_has_a_layer():
    unplaced = [module_name(p) for p in modules("testbed") if module_name(p) != "testbed"
                and layer_of(module_name(p)) is None]
    assert not unplaced, f"modules outside every layer (add them to LAYERS): {unplaced}"


@pytest.mark.parametrize("path", modules("testbed"), ids=lambda p: module_name(p))
def test_no_upward_import(path):
    own = layer_of(module_name(path))
    if own is None:
        return
    upward = [f"{path.relative_to(ROOT)}:{line} imports {name}" for name, line in imports(path)
              if layer_of(name) is not None and layer_of(name) > own]
    assert not upward, "\n".join(upward)


@pytest.mark.parametrize("path", modules("estimators"), ids=lambda p: module_name(p))
def test_estimators_never_import_testbed(path):
    bad = [f"{path.relative_to(ROOT)}:{line} imports {name}" for name, line in imports(path)
           if name == "testbed" or name.startswith("testbed.")]
    assert not bad, "\n".join(bad)


def test_the_contract_catches_an_upward_import(tmp_path):
    """The checker itself: a physics module importing the run layer is reported."""
    fake = tmp_path / "bad.py"
    fake.write_text("def f():\n    from testbed.run import run\n")
    found = [(name, line) for name, line in imports(fake) if layer_of(name) > layer_of("testbed.physics.plant")]
    assert found == [("testbed.run", 2), ("testbed.run.run", 2)]
