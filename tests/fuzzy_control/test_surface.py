"""``dualarm-fuzzy-surface``: JSON schema, PNG validity, options, in-process and as a console
script."""

import json
import math
import struct
import subprocess
import sys
import zlib
from pathlib import Path

import numpy as np
import pytest

from dualarm_fuzzy_control import surface
from dualarm_reporting import surface_figures

PAPER_TABLE = ["NB NB NM NS Z", "NB NM NS Z PS", "NM NS Z PS PM", "NS Z PS PM PB", "Z PS PM PB PB"]
IN = ["NB", "NS", "Z", "PS", "PB"]
OUT = ["NB", "NM", "NS", "Z", "PS", "PM", "PB"]
SCRIPT = Path(sys.executable).parent / "dualarm-fuzzy-surface"


def check_schema(d: dict, grid: int, R: float):
    required = {"universe", "inputs", "output", "rules", "operators", "grid", "surface"}
    assert required <= set(d) and set(d) - required <= {"part", "scaling"}
    assert d["universe"] == {"min": -1.0, "max": 1.0, "points": 201}
    assert [i["name"] for i in d["inputs"]] == ["e", "de"]
    for inp in d["inputs"]:
        assert [t["label"] for t in inp["terms"]] == IN
        assert [t["center"] for t in inp["terms"]] == [-1.0, -0.5, 0.0, 0.5, 1.0]
        assert all(
            set(t) == {"label", "center", "sigma"} and t["sigma"] == 0.2123 for t in inp["terms"]
        )
    assert d["output"]["name"] == "u" and [t["label"] for t in d["output"]["terms"]] == OUT
    assert np.allclose(
        [t["center"] for t in d["output"]["terms"]], np.linspace(-1, 1, 7), atol=1e-15
    )
    assert all(t["sigma"] == 0.1415 for t in d["output"]["terms"])
    assert d["rules"] == {IN[i]: dict(zip(IN, PAPER_TABLE[i].split())) for i in range(5)}
    assert d["operators"] == {
        "and": "min",
        "implication": "min",
        "aggregation": "max",
        "defuzzification": "centroid",
    }
    assert d["grid"]["e"] == pytest.approx(list(np.linspace(-R, R, grid)), abs=1e-15)
    assert d["grid"]["de"] == d["grid"]["e"]
    S = np.array(d["surface"], dtype=float)
    assert S.shape == (grid, grid) and np.all(np.isfinite(S)) and np.all(np.abs(S) < 1.0)
    return S


def check_png(path: Path):
    raw = path.read_bytes()
    assert raw[:8] == b"\x89PNG\r\n\x1a\n"
    length, kind = struct.unpack(">I4s", raw[8:16])
    assert kind == b"IHDR" and length == 13
    w, h = struct.unpack(">II", raw[16:24])
    assert w > 200 and h > 200
    assert zlib.crc32(raw[12:29]) == struct.unpack(">I", raw[29:33])[0]  # IHDR checksum
    assert raw[-8:-4] == b"IEND"
    import matplotlib.image

    img = matplotlib.image.imread(path)
    assert img.shape[:2] == (h, w) and float(np.std(img)) > 0.01  # not a blank image


def test_main_in_process_json_png(tmp_path, capsys):
    j, p = tmp_path / "pi.json", tmp_path / "sub" / "pi.png"
    assert (
        surface_figures.main(
            ["--part", "pi", "--grid", "31", "--range", "1.5", "--json", str(j), "--png", str(p)]
        )
        == 0
    )
    printed = capsys.readouterr().out.split()
    assert printed == [str(j), str(p)]
    d = json.loads(j.read_text())
    S = check_schema(d, 31, 1.5)
    assert d["part"] == "pi" and d["scaling"] == {
        "SF3_1_rad": 10.0,
        "SF4_s_rad": 1.0,
        "SFdu_N_m": 20.0,
    }
    g = np.array(d["grid"]["e"])
    # saturation: rows/columns beyond |1| repeat the edge of the square
    out = g > 1.0 + 1e-9
    edge_hi = int(np.argmin(np.abs(g - 1.0)))
    assert abs(g[edge_hi] - 1.0) < 1e-12 and out.sum() == 5
    np.testing.assert_allclose(
        S[out], np.broadcast_to(S[edge_hi], S[out].shape), atol=1e-12, rtol=0
    )
    np.testing.assert_allclose(
        S[:, out], np.broadcast_to(S[:, [edge_hi]], S[:, out].shape), atol=1e-12, rtol=0
    )
    assert np.all(S[out] == S[out][0])  # clipped inputs: identical bits
    # odd symmetry and the paper's case 1 (e_N = PB, de_N = Z -> nearest term PM)
    np.testing.assert_allclose(S, -S[::-1, ::-1], atol=1e-13)
    zero = int(np.argmin(np.abs(g)))
    assert abs(S[edge_hi, zero] - 2 / 3) < abs(S[edge_hi, zero] - 1 / 3)
    check_png(p)


def test_main_out_writes_both_parts(tmp_path, capsys):
    assert surface_figures.main(["--out", str(tmp_path / "s"), "--grid", "11"]) == 0
    names = ["surface_pd.json", "surface_pd.png", "surface_pi.json", "surface_pi.png"]
    assert capsys.readouterr().out.split() == [str(tmp_path / "s" / n) for n in names]
    pd_, pi_ = (
        json.loads((tmp_path / "s" / n).read_text())
        for n in ("surface_pd.json", "surface_pi.json")
    )
    check_schema(pd_, 11, 1.0)
    assert pd_["part"] == "pd" and pd_["scaling"] == {
        "SF1_1_rad": 10.0,
        "SF2_s_rad": 1.0,
        "SFu_N_m": 1500.0,
    }
    # same rule table and terms: the normalized surfaces are the same, only the scaling differs
    assert pd_["surface"] == pi_["surface"]
    for n in names[1::2]:
        check_png(tmp_path / "s" / n)


def test_params_option_changes_the_system(tmp_path):
    f = tmp_path / "c.yaml"
    f.write_text("/**:\n  ros__parameters:\n    universe_points: 51\n    pd_sf_u_N_m: 900.0\n")
    j = tmp_path / "s.json"
    base = surface.default_params_files()
    assert (
        surface_figures.main(
            ["--params", str(base[1]), "--params", str(f), "--grid", "5", "--json", str(j)]
        )
        == 0
    )
    d = json.loads(j.read_text())
    assert d["universe"]["points"] == 51 and d["scaling"]["SFu_N_m"] == 900.0


def test_errors(tmp_path, capsys):
    with pytest.raises(SystemExit) as ei:
        surface_figures.main([])
    assert ei.value.code == 2
    with pytest.raises(SystemExit):
        surface_figures.main(["--grid", "1", "--json", str(tmp_path / "x.json")])
    bad = tmp_path / "bad.yaml"
    bad.write_text("/**:\n  ros__parameters:\n    universe_points: 2\n")
    assert surface_figures.main(["--params", str(bad), "--json", str(tmp_path / "x.json")]) == 2
    err = capsys.readouterr().err
    assert str(bad) in err and "universe_points" in err and "= 2" in err
    assert not (tmp_path / "x.json").exists()


def test_console_script_subprocess(tmp_path):
    assert SCRIPT.exists(), f"console script not installed at {SCRIPT}"
    j, p = tmp_path / "pd.json", tmp_path / "pd.png"
    r = subprocess.run(
        [str(SCRIPT), "--part", "pd", "--grid", "9", "--json", str(j), "--png", str(p)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == [str(j), str(p)]
    S = check_schema(json.loads(j.read_text()), 9, 1.0)
    assert S[4, 4] == pytest.approx(0.0, abs=1e-15) and math.copysign(1, S[8, 4]) == 1.0
    check_png(p)
