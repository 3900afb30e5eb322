"""Lint, as ament_flake8 runs it in ROS packages: ruff (pycodestyle errors, pyflakes) with ament's
99-column limit over the whole tree (settings in pyproject.toml)."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_ruff_passes_on_the_tree():
    ruff = Path(sys.executable).parent / "ruff"
    exe = str(ruff) if ruff.exists() else shutil.which("ruff")
    assert exe, "ruff is not installed (it is in the [test] extra: make venv)"
    r = subprocess.run(
        [exe, "check", "--no-cache", str(ROOT)],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=120,
    )
    assert r.returncode == 0, r.stdout[-4000:] + r.stderr[-1000:]


def test_ruff_format_is_clean():
    ruff = Path(sys.executable).parent / "ruff"
    exe = str(ruff) if ruff.exists() else shutil.which("ruff")
    r = subprocess.run(
        [exe, "format", "--check", "--no-cache", str(ROOT)],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=120,
    )
    assert r.returncode == 0, "run: .venv/bin/ruff format .\n" + r.stdout[-3000:]
