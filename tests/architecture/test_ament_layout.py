"""The `ros2 run` layout of the installed project (issue 4 item 5).

There is no ``ros2`` CLI on PyPI, so the lookup is done here exactly as ``ros2run`` does it:
``ament_index_python.get_package_prefix(pkg)`` through ``AMENT_PREFIX_PATH``, then an executable
file named EXE somewhere under ``<prefix>/lib/<pkg>/`` (exactly one). The checks run against the
install prefix of this interpreter (the venv), i.e. what ``make`` / ``pip install -e .`` produced;
``test_wheel_carries_the_layout`` builds a regular wheel in a scratch directory for the
non-editable path.
"""

from __future__ import annotations

import ast
import importlib.metadata
import importlib.util
import os
import random
import shutil
import signal
import subprocess
import sys
import time
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import pytest

from dualarm_msgs_util.dds import graph_env
from layout import PACKAGES

ROOT = Path(__file__).resolve().parents[2]
PREFIX = Path(sys.prefix)
#: (package, executable, node name it starts)
EXECUTABLES = (
    ("dualarm_sim", "plant_node", "plant"),
    ("dualarm_sim", "disturbance_node", "disturbance"),
    ("dualarm_trajectory", "trajectory_node", "trajectory"),
    ("dualarm_fuzzy_control", "fuzzy_controller_node", "arm1_joint1_controller"),
    ("dualarm_fuzzy_control", "grip_controller_node", "grip_controller"),
    ("dualarm_hardware", "effort_bridge_node", "effort_bridge"),
    ("dualarm_hardware", "stamp_relay_node", "stamp_relay"),
    ("dualarm_hardware", "controller_manager_node", "fuzzy_controller_manager"),
)
#: rosdep keys of Python libraries -> import name
PY_KEYS = {
    "python3-numpy": "numpy",
    "python3-scipy": "scipy",
    "python3-yaml": "yaml",
    "python3-matplotlib": "matplotlib",
    "python3-pil": "PIL",
    "python3-tqdm": "tqdm",
    "python3-numba": "numba",
}
REINSTALL = "reinstall the project: .venv/bin/python -m pip install -e '.[test]' (make venv)"


@pytest.fixture
def ament_env(monkeypatch):
    monkeypatch.setenv("AMENT_PREFIX_PATH", str(PREFIX))
    yield os.environ.copy()


def ros2run_executable(package: str, executable: str) -> Path | None:
    """``ros2 run``'s lookup: prefix of ``package`` from the ament index, then the one executable
    file named ``executable`` under ``<prefix>/lib/<package>`` (dot-folders skipped)."""
    from ament_index_python.packages import get_package_prefix

    base = Path(get_package_prefix(package)) / "lib" / package
    found = []
    for dirpath, dirnames, filenames in os.walk(base):
        dirnames[:] = sorted(d for d in dirnames if not d.startswith("."))
        for f in sorted(filenames):
            p = Path(dirpath) / f
            if f == executable and os.access(p, os.X_OK):
                found.append(p)
    assert len(found) <= 1, f"ros2 run would refuse: several executables {found}"
    return found[0] if found else None


def console_scripts() -> dict[str, str]:
    eps = importlib.metadata.entry_points(group="console_scripts")
    return {ep.name: ep.value for ep in eps if ep.dist is not None and ep.dist.name == "dualarm"}


# --- index and manifests ----------------------------------------------------------------------


def test_packages_resolve_through_the_ament_index(ament_env):
    from ament_index_python.packages import get_package_prefix, get_packages_with_prefixes

    every = get_packages_with_prefixes()
    for pkg in PACKAGES:
        assert pkg in every, f"{pkg} not in the ament index under {PREFIX}; {REINSTALL}"
        assert Path(get_package_prefix(pkg)).resolve() == PREFIX.resolve()
        marker = PREFIX / "share/ament_index/resource_index/packages" / pkg
        assert marker.is_file()


def _manifest(pkg: str) -> ET.Element:
    path = PREFIX / "share" / pkg / "package.xml"
    assert path.is_file(), f"{path} missing; {REINSTALL}"
    assert path.read_bytes() == (ROOT / "ament" / pkg / "package.xml").read_bytes(), (
        f"installed {path} differs from ament/{pkg}/package.xml; {REINSTALL}"
    )
    return ET.parse(path).getroot()


def _imports(pkg: str) -> tuple[set[str], set[str]]:
    """Top-level modules imported in the Python package ``pkg``: (at module level, anywhere).

    "Anywhere" includes imports inside function bodies: a lazy import is still a dependency, and
    hiding a cycle in one is what ``test_imports_point_down_only`` forbids.
    """
    eager: set[str] = set()
    every: set[str] = set()

    def names(node):
        if isinstance(node, ast.Import):
            return {a.name.split(".")[0] for a in node.names}
        if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            return {node.module.split(".")[0]}
        return set()

    for f in (ROOT / pkg).rglob("*.py"):
        tree = ast.parse(f.read_text(), filename=str(f))
        for node in ast.walk(tree):
            every |= names(node)
        stack = list(tree.body)
        while stack:  # module level, including if/try blocks and class bodies, but not functions
            node = stack.pop()
            eager |= names(node)
            if not isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                stack.extend(c for c in ast.iter_child_nodes(node) if isinstance(c, ast.stmt))
    return eager, every


@pytest.mark.parametrize("pkg", PACKAGES)
def test_package_xml_format3_with_real_dependencies(pkg, ament_env):
    from ament_index_python.packages import get_packages_with_prefixes

    root = _manifest(pkg)
    assert root.tag == "package" and root.get("format") == "3"
    assert root.findtext("name") == pkg
    assert root.findtext("version") == importlib.metadata.version("dualarm")
    assert root.findtext("license") and root.find("maintainer").get("email")
    assert root.find("export").findtext("build_type") == "ament_python"
    deps = {e.text for e in root.findall("exec_depend")}
    ros_index = set(get_packages_with_prefixes())
    ours = set(PACKAGES)
    for d in (
        deps
    ):  # every declared dependency is a real installed ROS package, one of ours, or a known key
        assert d in ros_index or d in PY_KEYS, (
            f"{pkg}/package.xml: exec_depend {d!r} is not installed"
        )
    eager, used = _imports(pkg)
    for m in sorted(
        m for m in used if m in ros_index and m not in ours
    ):  # every ROS package imported
        assert m in deps, f"{pkg} imports {m} but its package.xml does not exec_depend on it"
    for m in sorted(m for m in used if m in ours and m != pkg):  # ours, at any level
        assert m in deps, f"{pkg} imports {m} but does not exec_depend on it"
    for d in deps & (
        ros_index - ours - {"rclpy"}
    ):  # no message package declared that is never used
        assert d in used, f"{pkg}/package.xml declares {d} which no module of {pkg} imports"
    for key, mod in PY_KEYS.items():
        if mod in used:
            assert key in deps, f"{pkg} imports {mod} but does not exec_depend on {key}"


# --- executables ------------------------------------------------------------------------------


@pytest.mark.parametrize("pkg,exe,node", EXECUTABLES)
def test_ros2_run_resolves_to_the_venv_console_script(pkg, exe, node, ament_env):
    path = ros2run_executable(pkg, exe)
    assert path is not None, (
        f"ros2 run {pkg} {exe}: no executable in {PREFIX}/lib/{pkg}; {REINSTALL}"
    )
    assert path == PREFIX / "lib" / pkg / exe
    assert path.read_bytes() == (ROOT / "ament" / pkg / "lib" / exe).read_bytes(), REINSTALL
    # the wrapper hands over to <prefix>/bin/<exe> ...
    text = path.read_text()
    assert text.startswith("#!/bin/sh\n") and f'/../../bin/{exe}" "$@"' in text
    target = (path.parent / ".." / ".." / "bin" / exe).resolve()
    assert target == (PREFIX / "bin" / exe).resolve() and os.access(target, os.X_OK)
    # ... whose shebang is this venv's interpreter and whose entry point lives in the package
    shebang = target.read_text().splitlines()[0]
    assert shebang.startswith("#!")
    interp = Path(shebang[2:].strip().split()[0])
    assert interp.parent == PREFIX / "bin", f"{target} runs {interp}, not the venv's python"
    assert os.path.samefile(interp, sys.executable)
    entry = console_scripts().get(exe)
    assert entry is not None and entry.split(":")[0].split(".")[0] == pkg, entry
    module = entry.split(":")[0]
    assert importlib.util.find_spec(module) is not None, (
        f"{module} (entry point of {exe}) does not exist"
    )


def test_only_our_packages_have_executables_and_markers():
    lib_files = {
        (pkg, p.name) for pkg in PACKAGES for p in (ROOT / "ament" / pkg / "lib").glob("*")
    }
    assert lib_files == {(p, e) for p, e, _ in EXECUTABLES}
    markers = {p.name for p in (ROOT / "ament/resource_index/packages").iterdir()}
    assert markers == set(PACKAGES)
    for pkg, exe, _ in EXECUTABLES:
        assert os.access(ROOT / "ament" / pkg / "lib" / exe, os.X_OK), (
            f"ament/{pkg}/lib/{exe} lost its x bit"
        )


def test_params_are_installed_in_share():
    share = PREFIX / "share" / "dualarm_bringup" / "params"
    src = sorted(p.relative_to(ROOT / "params") for p in (ROOT / "params").rglob("*.yaml"))
    assert (share / "robot.yaml").is_file() and (share / "scenarios" / "paper.yaml").is_file(), (
        REINSTALL
    )
    missing = [str(p) for p in src if not (share / p).is_file()]
    assert not missing, f"not installed in {share}: {missing}; {REINSTALL}"


# --- a resolved executable really starts its node ------------------------------------------------


def _param_files() -> list[str]:
    from dualarm_msgs_util.param_files import default_param_files

    files = [str(p) for p in default_param_files("paper") if Path(p).is_file()]
    hw = ROOT / "params" / "hardware.yaml"
    return files + ([str(hw)] if hw.is_file() else [])


@pytest.mark.ros
def test_resolved_executables_start_their_nodes(ament_env):
    """Every executable found the ros2run way starts and its node shows up on the graph; SIGINT
    stops it."""
    import rclpy

    domain = random.randint(101, 230)
    env = graph_env(domain, ament_env)
    args = ["--ros-args"] + [a for f in _param_files() for a in ("--params-file", f)]
    procs = {}
    try:
        for pkg, exe, node in EXECUTABLES:
            extra = ["-r", f"__node:={node}"] if exe == "fuzzy_controller_node" else []
            procs[node] = subprocess.Popen(
                [str(ros2run_executable(pkg, exe))] + args + extra,
                env=env,
                stdin=subprocess.DEVNULL,
                stdout=subprocess.PIPE,
                stderr=subprocess.STDOUT,
                text=True,
            )
        ctx = rclpy.Context()
        rclpy.init(context=ctx, domain_id=domain)
        try:
            probe = rclpy.create_node("layout_probe", context=ctx)
            seen: set[str] = set()
            deadline = time.monotonic() + 20.0
            while time.monotonic() < deadline and seen != set(procs):
                seen = {n for n in probe.get_node_names() if n in procs}
                dead = [n for n, p in procs.items() if p.poll() is not None]
                assert not dead, {n: procs[n].communicate()[0][-2000:] for n in dead}
                time.sleep(0.1)
            assert seen == set(procs), f"nodes not on the graph: {set(procs) - seen}"
            probe.destroy_node()
        finally:
            rclpy.shutdown(context=ctx)
    finally:
        outs = _stop_all(procs)
    for node, (rc, out) in outs.items():
        assert rc in (0, -signal.SIGINT, 130), f"{node} exited {rc} on SIGINT:\n{out[-2000:]}"


def _stop_all(procs: dict[str, subprocess.Popen]) -> dict[str, tuple[int, str]]:
    """SIGINT, then SIGTERM, then SIGKILL; every process reaped."""
    for p in procs.values():
        if p.poll() is None:
            p.send_signal(signal.SIGINT)
    out = {}
    for name, p in procs.items():
        for sig in (None, signal.SIGTERM, signal.SIGKILL):
            if sig is not None and p.poll() is None:
                p.send_signal(sig)
            try:
                text = p.communicate(timeout=5.0)[0]
                break
            except subprocess.TimeoutExpired:
                continue
        out[name] = (p.returncode, text or "")
    return out


# --- the non-editable path: a regular wheel carries the same layout
# -------------------------------


@pytest.mark.slow
def test_wheel_carries_the_layout(tmp_path):
    """``pip wheel`` of a copy of the project: the data files sit under ``*.data/data/`` with the
    executable bit of the lib/ wrappers kept (pip restores it from the zip on install)."""
    src = tmp_path / "src"
    src.mkdir()
    for name in ("pyproject.toml", "setup.py", "README.md"):
        shutil.copy2(ROOT / name, src / name)
    for d in ("ament", "params") + PACKAGES:
        shutil.copytree(ROOT / d, src / d, ignore=shutil.ignore_patterns("__pycache__"))
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            "--no-deps",
            "-q",
            "-w",
            str(tmp_path / "dist"),
            str(src),
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    if r.returncode != 0 and "No matching distribution" in r.stderr:
        pytest.skip("build backend not available offline")
    assert r.returncode == 0, r.stderr[-3000:]
    (whl,) = (tmp_path / "dist").glob("dualarm-*.whl")
    with zipfile.ZipFile(whl) as z:
        info = {
            i.filename.split(".data/data/", 1)[1]: i
            for i in z.infolist()
            if ".data/data/" in i.filename
        }
    for pkg in PACKAGES:
        assert f"share/ament_index/resource_index/packages/{pkg}" in info
        assert f"share/{pkg}/package.xml" in info
    for pkg, exe, _ in EXECUTABLES:
        i = info[f"lib/{pkg}/{exe}"]
        assert (i.external_attr >> 16) & 0o111, f"lib/{pkg}/{exe} not executable in the wheel"
    assert "share/dualarm_bringup/params/robot.yaml" in info
    assert "share/dualarm_bringup/params/scenarios/paper.yaml" in info


def test_our_dependency_graph_is_acyclic():
    """colcon/rosdep refuse a dependency cycle between packages."""
    deps = {
        pkg: {
            e.text
            for e in ET.parse(ROOT / "ament" / pkg / "package.xml")
            .getroot()
            .findall("exec_depend")
        }
        & set(PACKAGES)
        for pkg in PACKAGES
    }
    done: list[str] = []
    while len(done) < len(PACKAGES):
        ready = [p for p in PACKAGES if p not in done and deps[p] <= set(done)]
        assert ready, f"dependency cycle among {set(PACKAGES) - set(done)}: {deps}"
        done += ready
    assert done[0] == "dualarm_msgs_util"


def test_imports_point_down_only():
    """The real imports (ast; function-level ones included) of each package name only packages of
    lower layers (the order of PACKAGES): no cycle, no upward edge, and the rclpy-free core modules
    stay rclpy-free."""
    for i, pkg in enumerate(PACKAGES):
        _eager, used = _imports(pkg)
        upward = sorted(m for m in used if m in PACKAGES[i + 1 :])
        assert not upward, f"{pkg} imports {upward}, which sit above it in {PACKAGES}"
    for rel in (
        "dualarm_msgs_util/names.py",
        "dualarm_msgs_util/params.py",
        "dualarm_model",
        "dualarm_sim/plant.py",
        "dualarm_sim/dynamics.py",
        "dualarm_sim/disturbances.py",
        "dualarm_trajectory/reference.py",
        "dualarm_fuzzy_control/controller.py",
        "dualarm_fuzzy_control/fuzzy.py",
        "dualarm_hardware/effort_bridge.py",
        "dualarm_hardware/stamp_relay.py",
        "dualarm_engine/inprocess.py",
        "dualarm_recording/bag.py",
        "dualarm_engine/metrics.py",
        "dualarm_bringup/orchestrator.py",
        "dualarm_bringup/launch.py",
        "dualarm_bringup/hardware.py",
    ):
        files = [ROOT / rel] if rel.endswith(".py") else sorted((ROOT / rel).rglob("*.py"))
        for f in files:
            tree = ast.parse(f.read_text(), filename=str(f))
            mods = {
                a.name.split(".")[0]
                for n in ast.walk(tree)
                if isinstance(n, ast.Import)
                for a in n.names
            }
            mods |= {
                n.module.split(".")[0]
                for n in ast.walk(tree)
                if isinstance(n, ast.ImportFrom) and n.module and n.level == 0
            }
            assert "rclpy" not in mods, f"{f.relative_to(ROOT)} is a core module but imports rclpy"
