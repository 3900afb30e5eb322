"""Package namespaces and kernel modules imported on first use (``dualarm_msgs_util.lazy``). No
rclpy needed: each check imports in a fresh interpreter."""

from __future__ import annotations

import subprocess
import sys
import types

import pytest

from dualarm_msgs_util.lazy import lazy_exports, lazy_module


def _fresh(code: str) -> str:
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    return r.stdout.strip()


@pytest.mark.parametrize(
    "module",
    [
        "dualarm_bringup.collector",
        "dualarm_recording.record_node",
        "dualarm_bringup.run",
        "dualarm_fuzzy_control.fuzzy_controller_node",
        "dualarm_sim.disturbance_node",
    ],
)
def test_a_graph_process_imports_no_compiled_kernel_it_does_not_call(module):
    """Importing a process's module loads neither numba nor scipy; the collector, the recorder
    and dualarm-run (for a graph) never call a kernel, the nodes only once built."""
    out = _fresh(f"import sys, {module}; print('numba' in sys.modules, 'scipy' in sys.modules)")
    assert out == "False False", (module, out)


def test_a_kernel_is_loaded_by_its_first_call_and_gives_the_same_bits():
    out = _fresh(
        "import sys\n"
        "from dualarm_sim.disturbances import noise_sample\n"
        "before = 'numba' in sys.modules\n"
        "x = noise_sample(7, 3, 0.5)\n"
        "import numpy as np\n"
        "ref = 0.5 * np.random.default_rng([7, 3]).standard_normal(4)\n"
        "print(before, 'numba' in sys.modules, np.array_equal(x, ref))"
    )
    assert out == "False True True"


def test_lazy_exports_imports_a_name_on_first_use_and_keeps_it():
    import dualarm_model

    assert "fk" in dir(dualarm_model) and "fk" in dualarm_model.__all__
    from dualarm_model.kinematics import fk

    assert dualarm_model.fk is fk and dualarm_model.__dict__["fk"] is fk
    assert dualarm_model.kinematics.fk is fk  # a submodule as an attribute, as before
    with pytest.raises(AttributeError, match="has no attribute 'nope'"):
        dualarm_model.nope  # noqa: B018


def test_lazy_exports_and_lazy_module_on_a_package_of_their_own():
    pkg = types.ModuleType("_lazy_probe")
    sys.modules["_lazy_probe"] = pkg
    try:
        all_, getattr_, dir_ = lazy_exports("_lazy_probe", {"json": ("dumps", "loads")})
        pkg.__getattr__ = getattr_
        assert all_ == ["dumps", "loads"] and {"dumps", "loads"} <= set(dir_())
        import json

        assert pkg.loads is json.loads and pkg.__dict__["loads"] is json.loads
        ns: dict = {}
        ns["m"] = lazy_module("json", ns, "m")
        assert not isinstance(ns["m"], types.ModuleType)
        assert ns["m"].dumps is json.dumps and ns["m"] is json  # rebound to the module itself
    finally:
        del sys.modules["_lazy_probe"]
