"""Params files parsed once (``load_documents``): documents in place of paths give the same values,
origins and error texts as the paths; one override layer (``merge_overrides``) gives each node what
a later params file would; overrides are checked like files (``check_overrides``)."""

from __future__ import annotations

import pytest

from dualarm_msgs_util import params as P
from dualarm_msgs_util.params import (
    ParamDocument,
    ParamError,
    check_files,
    check_overrides,
    document_from_text,
    load_documents,
    merge_overrides,
    resolve_node_params,
)
from dualarm_msgs_util.param_files import default_param_files
from dualarm_msgs_util.robot import ROBOT_SCHEMA, TASK_SCHEMA


def schemas():
    from dualarm_engine.schemas import graph_schemas

    return graph_schemas()


def test_documents_resolve_as_the_paths_do():
    files = default_param_files("paper_1khz", "closed_chain")
    docs = load_documents(files)
    assert [d.name for d in docs] == [str(f) for f in files]
    assert all(isinstance(d, ParamDocument) and len(d.digest) == 64 for d in docs)
    for node, schema in schemas().items():
        ov = {"dt_s": 0.002} if any(s.name == "dt_s" for s in schema) else None
        a = resolve_node_params(files, node, schema, ov)
        b = resolve_node_params(docs, node, schema, ov)
        assert a.values == b.values and a.origin == b.origin, node
    check_files(docs, schemas())


def test_load_documents_parses_each_file_once_and_the_cache_once_per_text(tmp_path, monkeypatch):
    parsed = []
    real = P.parse_params_text
    monkeypatch.setattr(P, "parse_params_text", lambda text, name: parsed.append(name) or real(
        text, name))  # fmt: skip
    f = tmp_path / "a.yaml"
    f.write_text("/**:\n  ros__parameters: {dt_s: 0.001}\n")
    docs = load_documents([f, f], cache=False)
    assert parsed == [str(f), str(f)]  # no cache: each entry parsed, once
    parsed.clear()
    d1 = load_documents([f])[0]  # the cache is the default
    d2 = load_documents([f], cache=True)[0]
    assert d1 is d2 and parsed == [str(f)]
    f.write_text("/**:\n  ros__parameters: {dt_s: 0.002}\n")  # a changed file is parsed anew
    d3 = load_documents([f], cache=True)[0]
    assert d3.sections["/**"]["dt_s"] == 0.002 and len(parsed) == 2
    assert load_documents([d3]) == (d3,) and docs[0].sections == d1.sections
    t = document_from_text("plant:\n  ros__parameters: {substeps: 4}\n", "mine.yaml")
    assert t.name == "mine.yaml" and t.sections == {"plant": {"substeps": 4}}


def test_errors_name_the_file_the_key_and_the_value_as_with_paths(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("plant:\n  ros__parameters: {substeps: 0}\n")
    unknown = tmp_path / "unknown.yaml"
    unknown.write_text("plant:\n  ros__parameters: {substepz: 4}\n")
    broken = tmp_path / "broken.yaml"
    broken.write_text("plant: [\n")
    for f in (bad, unknown, broken):
        with pytest.raises(ParamError) as by_path:
            check_files([f], schemas())
        with pytest.raises(ParamError) as by_doc:
            check_files(load_documents([f]) if f is not broken else [f], schemas())
        assert str(by_path.value) == str(by_doc.value) and str(f) in str(by_doc.value)
    with pytest.raises(ParamError) as exc:
        check_files(load_documents([bad]), schemas())
    assert str(exc.value).startswith(f"{bad}: plant.substeps = 0: must be >= ")
    with pytest.raises(ParamError, match=r"broken.yaml: not valid YAML"):
        load_documents([broken])
    with pytest.raises(ParamError, match=r"nope.yaml: cannot read parameter file"):
        load_documents([tmp_path / "nope.yaml"])


def test_one_override_layer_gives_each_node_what_a_later_params_file_would(tmp_path):
    """base.overrides / axis values (layer A, as a file or as data) then dualarm-run's options
    (layer B, overrides): a later wildcard value replaces an earlier node value of the key."""
    from dualarm_studies.sweep.spec import params_yaml

    a = {"/**": {"t_end_s": 3.0, "load_mass_kg": 2.0}, "plant": {"t_grasp_s": 1.5, "dt_s": 0.002}}
    b = {"/**": {"dt_s": 0.001}, "plant": {"substeps": 4}}
    f = tmp_path / "a.yaml"
    f.write_text(params_yaml(a))
    files = default_param_files("paper") + [f]
    merged = merge_overrides(a, b)
    assert merged == {
        "/**": {"t_end_s": 3.0, "load_mass_kg": 2.0, "dt_s": 0.001},
        "plant": {"t_grasp_s": 1.5, "substeps": 4},
    }
    assert a["plant"] == {"t_grasp_s": 1.5, "dt_s": 0.002}  # the layers are not changed
    for schema in (ROBOT_SCHEMA, TASK_SCHEMA):
        names = {s.name for s in schema}

        def own(ov):
            return {k: v for k, v in {**ov["/**"], **ov["plant"]}.items() if k in names}

        as_file = resolve_node_params(files, "plant", schema, own(b), partial=True)
        as_data = resolve_node_params(
            default_param_files("paper"), "plant", schema, own(merged), partial=True
        )
        assert as_file.values == as_data.values
    assert merge_overrides(None, {}) == {}


@pytest.mark.parametrize(
    "ov,text",
    [
        ({"plant": {"substeps": 0}}, "override plant.substeps = 0: must be >= "),
        ({"plant": {"substepz": 4}}, "override plant.substepz = 4: unknown parameter of node"),
        ({"/**": {"nope": 1.0}}, "override /**.nope = 1.0: no node has a parameter 'nope'"),
        ({"/**": {"load_mass_kg": -1.0}}, "override /**.load_mass_kg = -1.0: must be > 0"),
        ({"planet": {"x": 1}}, "override planet: names no node of this graph"),
        ({"plant": {"dt_s": 1}}, "override plant.dt_s = 1: 1 is an integer; write 1.0"),
    ],
)
def test_overrides_are_checked_like_a_file_naming_key_and_value(ov, text):
    with pytest.raises(ParamError) as exc:
        check_overrides(ov, schemas())
    assert str(exc.value).startswith(text), str(exc.value)
