"""Each room keeps its own libraries (docs/architecture.md "Rooms"), read from the real imports
(ast; function-level ones included) of every module of our packages: matplotlib only in
dualarm_reporting, dask, distributed and optuna only in dualarm_studies, rclpy never in
dualarm_engine, and no module importing another module's private (leading underscore) names.
tools/ and tests/ are not packages and may import anything."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

from layout import PACKAGES, ROOT

#: library -> the only package that may import it
OWNED = {
    "matplotlib": "dualarm_reporting",
    "dask": "dualarm_studies",
    "distributed": "dualarm_studies",
    "optuna": "dualarm_studies",
}
#: package -> libraries it never imports
FORBIDDEN = {"dualarm_engine": {"rclpy"}}


def _modules(pkg: str) -> list[Path]:
    return sorted(p for p in (ROOT / pkg).rglob("*.py") if "__pycache__" not in p.parts)


def _tree(path: Path) -> ast.Module:
    return ast.parse(path.read_text(), filename=str(path))


def _imported(tree: ast.Module) -> set[str]:
    """Top-level names of every module an ``import`` or absolute ``from`` names, at any level."""
    out: set[str] = set()
    for n in ast.walk(tree):
        if isinstance(n, ast.Import):
            out |= {a.name.split(".")[0] for a in n.names}
        elif isinstance(n, ast.ImportFrom) and n.level == 0 and n.module:
            out.add(n.module.split(".")[0])
    return out


def _private_imports(path: Path, tree: ast.Module) -> list[str]:
    """``from <one of our modules> import _name`` (absolute or relative), as 'module._name'."""
    package = path.relative_to(ROOT).parent.parts  # the importing module's package
    found = []
    for n in ast.walk(tree):
        if not isinstance(n, ast.ImportFrom):
            continue
        if n.level:  # relative: level 1 is the module's own package, 2 its parent, ...
            base = package[: len(package) - (n.level - 1)]
            module = ".".join(base + ((n.module,) if n.module else ()))
        else:
            module = n.module or ""
        if module.split(".")[0] in PACKAGES:
            found += [f"{module}.{a.name}" for a in n.names if a.name.startswith("_")]
    return found


@pytest.mark.parametrize("pkg", PACKAGES)
def test_libraries_stay_in_their_rooms(pkg):
    bad = []
    for f in _modules(pkg):
        used = _imported(_tree(f))
        for lib, owner in OWNED.items():
            if lib in used and pkg != owner:
                bad.append(f"{f.relative_to(ROOT)} imports {lib} (only {owner} may)")
        for lib in FORBIDDEN.get(pkg, ()):
            if lib in used:
                bad.append(f"{f.relative_to(ROOT)} imports {lib} ({pkg} never does)")
    assert not bad, "\n".join(bad)


@pytest.mark.parametrize("pkg", PACKAGES)
def test_no_module_imports_a_private_name_of_another(pkg):
    bad = []
    for f in _modules(pkg):
        rel = f.relative_to(ROOT).as_posix()
        bad += [f"{rel} imports {name}" for name in _private_imports(f, _tree(f))]
    assert not bad, "\n".join(bad)


def test_the_checks_see_what_they_look_for(tmp_path):
    """The readers themselves: a function-level import, a relative private import, an alias."""
    tree = ast.parse("def f():\n    import matplotlib.pyplot as plt\n")
    assert "matplotlib" in _imported(tree)
    mod = ROOT / "dualarm_engine" / "x.py"
    tree = ast.parse("from .metrics import _helper, ok\nfrom dualarm_sim.plant import _y as y\n")
    assert _private_imports(mod, tree) == [
        "dualarm_engine.metrics._helper",
        "dualarm_sim.plant._y",
    ]
    tree = ast.parse("from numpy import _core\n")
    assert _private_imports(mod, tree) == []


@pytest.mark.parametrize("pkg", PACKAGES)
def test_every_module_is_in_the_architecture_doc(pkg):
    """docs/architecture.md ("Rooms") names every module of every package, so a newcomer finds the
    room of any file there."""
    text = (ROOT / "docs" / "architecture.md").read_text()
    rooms = text.split("## Rooms", 1)[1].split("\n## ", 1)[0]
    section = rooms.split(f"### `{pkg}`", 1)
    assert len(section) == 2, f"docs/architecture.md has no section for {pkg}"
    section = section[1].split("\n### ", 1)[0]
    missing = [
        f.relative_to(ROOT / pkg).as_posix()
        for f in _modules(pkg)
        if f.name != "__init__.py" and f"`{f.name}`" not in section
    ]
    assert not missing, f"docs/architecture.md, section {pkg}, does not name {missing}"
