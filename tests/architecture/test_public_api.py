"""Each package's ``__all__`` equals the "Public API" table of docs/architecture.md, and every
exported name is importable without rclpy."""

from __future__ import annotations

import importlib
import re
import subprocess
import sys
from pathlib import Path

import pytest
from layout import PACKAGES

ROOT = Path(__file__).resolve().parents[2]


def documented() -> dict[str, dict[str, list[str]]]:
    text = (ROOT / "docs" / "architecture.md").read_text()
    section = text.split("## Public API", 1)[1].split("\n## ", 1)[0]
    out: dict[str, dict[str, list[str]]] = {}
    for line in section.splitlines():
        m = re.match(r"\| `(\w+)` \| `([\w.]+)` \| (.*) \|$", line)
        if m:
            out.setdefault(m[1], {})[m[2]] = re.findall(r"`(\w+)`", m[3])
    return out


@pytest.mark.parametrize("pkg", PACKAGES)
def test_all_equals_the_documented_api(pkg):
    doc = documented()
    assert pkg in doc, f"docs/architecture.md lists no public API of {pkg}"
    mod = importlib.import_module(pkg)
    want = [n for names in doc[pkg].values() for n in names]
    assert sorted(mod.__all__) == sorted(want), f"{pkg}.__all__ differs from docs/architecture.md"
    for sub, names in doc[pkg].items():
        m = importlib.import_module(f"{pkg}.{sub}")
        for n in names:
            assert getattr(mod, n) is getattr(m, n), f"{pkg}.{n} is not {pkg}.{sub}.{n}"


def test_public_api_imports_without_rclpy():
    code = (
        "import sys\n"
        + "".join(f"import {p}\n" for p in PACKAGES)
        + "assert 'rclpy' not in sys.modules, sorted(m for m in sys.modules if 'rclpy' in m)\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
