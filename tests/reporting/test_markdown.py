"""The one table helper and number format of the reports (dualarm_reporting.markdown), and the
run summary of ``dualarm-run`` that uses them."""

from __future__ import annotations

import math

import pytest

from dualarm_reporting.markdown import RESOLUTION, fmt, load_drop, table


def test_fmt_four_significant_digits_booleans_and_missing():
    assert fmt(12.3456) == "12.35"
    assert fmt(1.5e-5) == "1.500e-05"
    assert fmt(123456.0) == "1.235e+05"
    assert fmt(0.0) == "0"
    assert fmt(3) == "3" and fmt(True) == "yes" and fmt(False) == "no"
    assert fmt(None) == "–" and fmt("text") == "text"
    assert fmt(math.inf) == "inf"
    # counts per reason (the hardware report's dropped states) are written as Python writes them
    assert fmt({"stale": 2}) == "{'stale': 2}"


def test_fmt_rounds_below_the_resolution_of_the_unit_to_zero():
    # the paper model's friction margin of a grasp at the limit: float64 round-off
    assert fmt(-3.553e-15, "N") == "0"
    assert fmt(-3.553e-15) == "-3.553e-15"  # without a unit: as it is
    for unit, r in RESOLUTION.items():
        assert fmt(0.99 * r, unit) == "0" and fmt(-0.99 * r, unit) == "0"
        assert fmt(1.01 * r, unit) == fmt(1.01 * r) != "0"
    assert fmt(1e-12, "no such unit") == "1.000e-12"
    assert fmt(2, "N") == "2" and fmt(None, "N") == "–"


def test_load_drop_says_when_a_load_left_the_grasp():
    assert load_drop({"load_drop_m": 14.73, "drop_t_s": 2.3171}) == "dropped at t = 2.317 s"
    assert load_drop({"load_drop_m": 14.73, "drop_t_s": 2.3171}, " m") == "dropped at t = 2.317 s"
    assert load_drop({"load_drop_m": 0.0113, "drop_t_s": None}, " m") == "1.130e-02 m"
    assert load_drop({"load_drop_m": 4e-17, "drop_t_s": None}, " m") == "0 m"
    assert load_drop({}) == "–"


def test_table_lines_escape_and_align():
    assert table(("a", "b|c"), [(1, 2.5), ("x", None)]) == [
        "| a | b\\|c |",
        "| --- | --- |",
        "| 1 | 2.5 |",
        "| x | – |",
    ]
    assert table(("a", "b", "c", "d"), [], align="lrc-")[1] == "| :--- | ---: | :---: | --- |"
    with pytest.raises(ValueError):
        table(("a", "b"), [], align="l")


def test_table_parses_as_markdown():
    from markdown_it import MarkdownIt

    text = "\n".join(table(("quantity", "value"), [("max |e|", 1e-3), ("held", True)]))
    toks = MarkdownIt("commonmark").enable("table").parse(text)
    cells = [t.content for t in toks if t.type == "inline"]
    assert cells == ["quantity", "value", "max |e|", "1.000e-03", "held", "yes"]


def _run(margin: float, held: bool, drop_m: float, drop_t: float | None) -> dict:
    return {
        "final_abs_error_rad": [1.234e-5, 2e-6, 0.0, 3e-15],
        "final_forces_N": {"F1": 25.123, "F2": 24.9},
        "min_friction_margin_N": margin,
        "grasp_held": held,
        "slip_events": 0 if held else 1,
        "load_drop_m": drop_m,
        "drop_t_s": drop_t,
    }


def test_run_summary_lines_show_what_the_model_resolves():
    from dualarm_bringup.run import summary_lines

    doc = {
        "plant_model": "paper",
        "engine": "inprocess",
        "t_end": 4.0,
        "dt": 0.001,
        "mg_over_2mu_N": 24.525,
        "runs": {
            "pi_pd": _run(-3.553e-15, True, 0.0, None),
            "pd": _run(-0.5, False, 14.73, 2.317),
        },
    }
    head, cols, held, dropped = summary_lines(doc)
    assert head.startswith("paper model (inprocess)")
    assert cols.split()[-2:] == ["load", "drop"]
    assert held.split() == ["pi_pd", "1.234e-05", "25.12", "24.9", "0", "yes", "0", "0", "m"]
    assert dropped.split()[:7] == ["pd", "1.234e-05", "25.12", "24.9", "-0.5", "no", "1"]
    assert dropped.endswith("dropped at t = 2.317 s") and "14.73" not in dropped


def test_report_metrics_table_rounds_and_says_when_the_load_dropped():
    from dualarm_reporting.report import metrics_table

    doc = {
        "runs": {"pi_pd": _run(-3.553e-15, True, 0.0, None), "pd": _run(-0.5, False, 14.73, 2.317)}
    }
    rows = {
        r.split(" | ")[0].lstrip("| "): r.split(" | ") for r in metrics_table(doc, ["pi_pd", "pd"])
    }
    margin = rows["min friction margin (grasped)"]
    assert margin[3:5] == ["0", "-0.5"]
    drop = rows["load drop below the grasp height"]
    assert drop[3:5] == ["0", "dropped at t = 2.317 s"]
