"""``dualarm-sweep SPEC --optimize OBJECTIVE``: search the spec's axes with Optuna (TPE, seeded
with the spec's seed), every trial one in-process run on the same Dask cluster, as many trials at
once as the cluster has worker threads. Writes ``DIR/trials.csv`` (one row per trial, as they
finish), ``DIR/best_params.yaml`` (a params file ``dualarm-run --params`` takes) and
``DIR/best.json``.

The objective is a metric column of results.csv or a weighted sum of them, e.g.
``rms_error_rad + 1e-6*torque_tv_N_m_per_s`` (terms ``[w*]metric`` joined by ``+`` or
``-``). A trial whose run fails, or whose objective metric is empty (e.g. no friction margin
when never grasped), is a failed trial. A stopped search resumes: the trials in DIR/trials.csv
are given back to the study, and only the remaining ones run.
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path
from typing import Any, Sequence

from dualarm_msgs_util.progress import Bar

from .results import BOOL_COLUMNS, ResultsStore, columns
from .payload import make_payload
from .runner import METRIC_COLUMNS, run_payload
from .spec import Spec, SpecError, params_yaml, run_params_doc

_TERM = re.compile(r"^\s*(?:([0-9.eE+-]+)\s*\*\s*)?([A-Za-z_][A-Za-z0-9_]*)\s*$")


def parse_objective(text: str) -> list[tuple[float, str]]:
    """``"a + 0.5*b - 2*c"`` -> [(1.0, "a"), (0.5, "b"), (-2.0, "c")]. SpecError on a bad term."""
    terms = []
    s = text.replace(" ", "")
    parts = re.split(r"(?<![eE*])([+-])", s)
    sign = 1.0
    tokens = [p for p in parts if p != ""]
    i = 0
    while i < len(tokens):
        tok = tokens[i]
        if tok in "+-":
            sign = -1.0 if tok == "-" else 1.0
            i += 1
            continue
        m = _TERM.match(tok)
        if not m:
            raise SpecError(
                f"--optimize {text!r}: cannot read the term {tok!r} (expected [weight*]metric)"
            )
        w = float(m.group(1)) if m.group(1) else 1.0
        name = m.group(2)
        if name not in METRIC_COLUMNS:
            raise SpecError(
                f"--optimize {text!r}: unknown metric {name!r} "
                f"(metrics: {', '.join(METRIC_COLUMNS)})"
            )
        terms.append((sign * w, name))
        sign = 1.0
        i += 1
    if not terms:
        raise SpecError(f"--optimize {text!r}: no metric")
    return terms


def objective_value(row: dict, terms: Sequence[tuple[float, str]]) -> float | None:
    """The objective of a results row (None: failed run or an empty metric)."""
    if row.get("status") != "ok":
        return None
    total = 0.0
    for w, name in terms:
        v = row.get(name)
        if v is None:
            return None
        v = float(v) if name not in BOOL_COLUMNS else (1.0 if v else 0.0)
        if not math.isfinite(v):
            return None
        total += w * v
    return total


def distributions(spec: Spec) -> dict[str, Any]:
    import optuna.distributions as od

    out = {}
    for a in spec.axes:
        if a.dist == "uniform":
            out[a.key] = od.FloatDistribution(a.args[0], a.args[1])
        elif a.dist == "loguniform":
            out[a.key] = od.FloatDistribution(a.args[0], a.args[1], log=True)
        elif a.dist == "integers":
            out[a.key] = od.IntDistribution(a.args[0], a.args[1] - 1)
        else:
            out[a.key] = od.CategoricalDistribution(list(a.args))
    return out


def optimize(
    spec: Spec, out: Path, client, terms, direction: str, trials: int, progress: bool = True
) -> dict:
    """Run the search; returns {"value", "number", "params", "params_file"} of the best trial."""
    import optuna
    from dask.distributed import as_completed

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    out.mkdir(parents=True, exist_ok=True)
    dists = distributions(spec)
    axis_keys = [a.key for a in spec.axes]
    store = ResultsStore(
        out / "trials.csv", columns(axis_keys) + ["objective"], {a.key: a.kind for a in spec.axes}
    )
    meta = {
        "spec": str(spec.path),
        "objective": [[w, n] for w, n in terms],
        "direction": direction,
        "axes": axis_keys,
        "axis_kinds": {a.key: a.kind for a in spec.axes},
        "plant": spec.plant,
        "controller": spec.controller,
        "scenario": spec.scenario,
    }
    meta_path = out / "optimize.json"
    if meta_path.exists():
        old = json.loads(meta_path.read_text())
        if {k: old.get(k) for k in meta} != meta:
            raise SpecError(
                f"--out {out}: holds another search ({old.get('spec')}, "
                f"objective {old.get('objective')}); "
                "use a new --out"
            )
    meta_path.write_text(json.dumps(meta, indent=1) + "\n")

    study = optuna.create_study(
        direction=direction, sampler=optuna.samplers.TPESampler(seed=spec.seed)
    )
    done = store.rows()
    for r in done:
        value = objective_value(r, terms)
        params = {k: r[k] for k in axis_keys}
        state = (
            optuna.trial.TrialState.COMPLETE if value is not None else optuna.trial.TrialState.FAIL
        )
        study.add_trial(
            optuna.trial.create_trial(params=params, distributions=dists, value=value, state=state)
        )
    n_next = len(done)
    parallel = max(1, sum(client.nthreads().values()))
    bar = Bar(trials, "optimize", runs=True, enabled=progress, initial=min(len(done), trials))
    running: dict = {}
    ac = as_completed()

    def submit():
        nonlocal n_next
        trial = study.ask(dists)
        rid = f"t{n_next:04d}"
        n_next += 1
        p = make_payload(spec, rid, dict(trial.params))
        fut = client.submit(run_payload, p, key=f"dualarm-trial-{id(study)}-{rid}", pure=False)
        running[fut.key] = (trial, p)
        ac.add(fut)

    try:
        while n_next < trials and len(running) < parallel:
            submit()
        for fut in ac:
            trial, p = running.pop(fut.key)
            try:
                row = fut.result()
            except Exception as exc:  # noqa: BLE001 - KilledWorker
                row = {
                    "run_id": p["run_id"],
                    **p["values"],
                    "status": "lost",
                    "error": f"{type(exc).__name__}: {exc}",
                }
            value = objective_value(row, terms)
            row["objective"] = value
            store.append(row)
            if value is None:
                study.tell(trial, state=optuna.trial.TrialState.FAIL)
            else:
                study.tell(trial, value)
            bar.advance(value is None)
            fut.release()
            if n_next < trials:
                submit()
    finally:
        bar.close()
    store.finalize()
    complete = [t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE]
    if not complete:
        raise RuntimeError("no trial completed (every run failed); see DIR/trials.csv")
    best = study.best_trial
    objective_text = " + ".join(f"{w:g}*{n}" for w, n in terms)
    header = (
        f"dualarm-sweep --optimize: best of {len(study.trials)} trials "
        f"({direction} {objective_text} = {best.value!r}, trial {best.number})\n"
        f"spec {spec.path}; plant {spec.plant}, controller "
        f"{spec.controller}, scenario {Path(spec.scenario).stem}"
    )
    text = params_yaml(run_params_doc(spec, best.params), header=header)
    pf = out / "best_params.yaml"
    pf.write_text(text)
    doc = {
        "value": best.value,
        "number": best.number,
        "params": best.params,
        "params_file": str(pf),
        "objective": objective_text,
        "direction": direction,
        "trials": len(study.trials),
        "complete": len(complete),
    }
    (out / "best.json").write_text(json.dumps(doc, indent=1) + "\n")
    return doc
