"""The params files of a run, in order: the node files, the plant model's grasp file, the
scenario (what dualarm-run, dualarm-sweep and the tools read)."""

from __future__ import annotations

import pytest
import yaml

from dualarm_msgs_util.names import PLANT_MODELS
from dualarm_msgs_util.param_files import (
    PARAM_FILE_ORDER,
    default_param_files,
    grasp_param_file,
    params_dir,
)


def test_without_a_plant_the_node_files_then_the_scenario():
    files = default_param_files("paper")
    assert [f.name for f in files] == [*PARAM_FILE_ORDER, "paper.yaml"]
    assert all(f.is_file() for f in files)


@pytest.mark.parametrize("plant", PLANT_MODELS)
def test_a_plants_grasp_file_comes_after_the_node_files_and_before_the_scenario(plant):
    files = default_param_files("paper_1khz", plant)
    grasp = grasp_param_file(plant)
    expected = [params_dir() / f for f in PARAM_FILE_ORDER]
    expected += [grasp] if grasp is not None else []
    assert files == expected + [params_dir() / "scenarios" / "paper_1khz.yaml"]


def test_only_the_closed_chain_has_a_grasp_file_and_it_sets_only_the_grip_controller():
    """The rigid closed chain's grasp (the load cannot turn between the tips): the command
    decoupling. Point contacts (mujoco) run with the node files' defaults; the paper model
    prescribes its forces."""
    assert {p for p in PLANT_MODELS if grasp_param_file(p) is not None} == {"closed_chain"}
    doc = yaml.safe_load(grasp_param_file("closed_chain").read_text())
    assert set(doc) == {"grip_controller"}
    assert doc["grip_controller"]["ros__parameters"]["command_decoupling_gain"] == 1.0
    assert grasp_param_file(None) is None
    assert grasp_param_file("no_such_plant") is None


def test_a_scenario_given_as_a_path_is_used_as_it_is(tmp_path):
    sc = tmp_path / "mine.yaml"
    sc.write_text("/**:\n  ros__parameters:\n    t_end_s: 1.0\n")
    assert default_param_files(sc, "closed_chain")[-1] == sc
