"""``dualarm-sweep``: many in-process runs on Dask, results as they finish, resumable.

    dualarm-sweep SPEC.yaml --out DIR [--scheduler ADDRESS] [--workers N] [--no-progress]
                  [--optimize OBJECTIVE [--minimize|--maximize] --trials N]

Without ``--scheduler`` it starts a Dask ``LocalCluster`` with one single-threaded worker process
per core (``--workers`` to change); with it, it runs on that cluster (``dask scheduler`` /
``dask worker``, dask-jobqueue, Kubernetes). The spec format and every output: docs/sweep.md.
Exit codes: 0 done (failed runs are rows with their error), 2 bad spec (nothing ran),
130 interrupted (the finished runs are in DIR/results.csv; the same command resumes).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import signal
import sys
import threading
import time
from pathlib import Path
from typing import Sequence

from dualarm_msgs_util.progress import Bar

from .results import ResultsStore, columns
from .payload import params_text, payloads
from .runner import run_payload
from .spec import Spec, SpecError, load_spec


def spec_fingerprint(spec: Spec, pl: Sequence[dict]) -> str:
    """Hash of everything that defines the runs (so that a resume never mixes two sweeps)."""
    h = hashlib.sha256()
    for p in pl:
        h.update(
            json.dumps(
                [
                    p["run_id"],
                    params_text(spec, p),
                    p["scenario"],
                    p["extra_files"],
                    p["plant"],
                    p["controller"],
                    p["t_end"],
                ]
                + ([True] if p.get("grip") else []),  # so that grip-off fingerprints stay
                sort_keys=True,
                default=str,
            ).encode()
        )
    return h.hexdigest()[:16]


def rerun_command(spec: Spec, params_file: Path) -> str:
    """The dualarm-run command that gives one run exactly its sweep parameters."""
    parts = [
        "dualarm-run",
        "--engine",
        "inprocess",
        "--scenario",
        spec.scenario,
        "--plant",
        spec.plant,
        "--controller",
        spec.controller,
    ]
    for p in spec.params:
        parts += ["--params", str(p)]
    parts += ["--params", str(params_file)]
    if spec.t_end is not None:
        parts += ["--t-end", repr(spec.t_end)]
    if spec.grip:
        parts += ["--grip", "on"]
    return " ".join(parts)


def prepare_out(spec: Spec, out: Path, pl: Sequence[dict]) -> None:
    """Create DIR, or check that it holds this same sweep; write DIR/sweep.json and DIR/params/."""
    out.mkdir(parents=True, exist_ok=True)
    fp = spec_fingerprint(spec, pl)
    meta_path = out / "sweep.json"
    if meta_path.exists():
        old = json.loads(meta_path.read_text())
        if old.get("fingerprint") != fp:
            raise SpecError(
                f"--out {out}: holds another sweep (spec {old.get('spec')}, fingerprint "
                f"{old.get('fingerprint')} != {fp}); use a new --out to start this one"
            )
    else:
        meta = {
            "spec": str(spec.path),
            "fingerprint": fp,
            "runs": len(pl),
            "axes": [a.key for a in spec.axes],
            "axis_kinds": {a.key: a.kind for a in spec.axes},
            "plant": spec.plant,
            "controller": spec.controller,
            "grip": spec.grip,
            "scenario": spec.scenario,
            "spec_text": spec.path.read_text(),
        }
        meta_path.write_text(json.dumps(meta, indent=1) + "\n")
    pdir = out / "params"
    pdir.mkdir(exist_ok=True)
    for p in pl:
        f = pdir / f"{p['run_id']}.yaml"
        if not f.exists():
            f.write_text(params_text(spec, p))


def _kinds(spec: Spec) -> dict[str, str]:
    return {a.key: a.kind for a in spec.axes}


def make_client(scheduler: str | None, workers: int | None):
    """A Dask client: on the cluster at ``scheduler``, or on a new LocalCluster (one single-thread
    worker process per core)."""
    from dask.distributed import Client, LocalCluster

    if scheduler:
        return Client(scheduler, timeout="30s"), None
    n = workers or os.cpu_count() or 1
    cluster = LocalCluster(
        n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None, silence_logs=40
    )
    return Client(cluster), cluster


def run_sweep(spec: Spec, out: Path, client, progress: bool = True) -> list[dict]:
    """Run every unfinished run of ``spec`` on ``client``; rows go to DIR/results.csv as they
    finish. Returns the final rows (sorted by run id)."""
    from dask.distributed import as_completed

    pl = payloads(spec)
    prepare_out(spec, out, pl)
    store = ResultsStore(out / "results.csv", columns([a.key for a in spec.axes]), _kinds(spec))
    done = store.finished()
    todo = [p for p in pl if p["run_id"] not in done]
    bar = Bar(len(pl), "sweep", runs=True, enabled=progress, initial=len(pl) - len(todo))
    fp = spec_fingerprint(spec, pl)
    futures = client.map(
        run_payload, todo, key=[f"dualarm-run-{fp}-{p['run_id']}" for p in todo], pure=False
    )
    by_key = {f.key: p for f, p in zip(futures, todo)}
    try:
        for fut in as_completed(futures):
            p = by_key[fut.key]
            try:
                row = fut.result()
            except Exception as exc:  # noqa: BLE001 - KilledWorker: its worker died every time it ran
                row = {
                    "run_id": p["run_id"],
                    **p["values"],
                    "status": "lost",
                    "error": f"{type(exc).__name__}: {exc}".replace("\n", " ")[:500],
                }
            store.append(row)
            bar.advance(row["status"] != "ok")
            fut.release()
    except BaseException:
        client.cancel(futures)
        raise
    finally:
        bar.close()
    return store.finalize()


def _interrupt(signum, _frame):
    raise KeyboardInterrupt


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(
        prog="dualarm-sweep",
        description=__doc__.split("\n\n")[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("spec", type=Path, help="the sweep spec (YAML; format in docs/sweep.md)")
    p.add_argument(
        "--out", type=Path, required=True, help="output directory (the same one resumes)"
    )
    p.add_argument(
        "--scheduler", default=None, help="address of an existing Dask scheduler (tcp://host:8786)"
    )
    p.add_argument(
        "--workers",
        type=int,
        default=None,
        help="LocalCluster worker processes (default: one per core)",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument(
        "--no-summary", action="store_true", help="do not write DIR/summary.md and its figures"
    )
    p.add_argument(
        "--optimize",
        metavar="OBJECTIVE",
        default=None,
        help="search the axes with Optuna for the best OBJECTIVE (a metric, or a weighted sum "
        "'rms_error_rad + 1e-6*torque_tv_N_m_per_s')",
    )
    g = p.add_mutually_exclusive_group()
    g.add_argument("--minimize", dest="direction", action="store_const", const="minimize")
    g.add_argument("--maximize", dest="direction", action="store_const", const="maximize")
    p.add_argument(
        "--trials", type=int, default=100, help="--optimize: number of trials (default 100)"
    )
    return p.parse_args(argv)


def main(argv=None) -> int:
    args = parse_args(argv)
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGTERM, signal.SIGHUP):
            signal.signal(sig, _interrupt)
    try:
        spec = load_spec(args.spec, optimize=bool(args.optimize))
        if args.optimize:
            from .optimize import parse_objective

            objective = parse_objective(args.optimize)
            if args.trials < 1:
                raise SpecError(f"--trials = {args.trials}: must be >= 1")
        else:
            pl = payloads(spec)
            prepare_out(spec, args.out, pl)
    except SpecError as exc:
        print(f"dualarm-sweep: error: {exc}", file=sys.stderr)
        return 2
    t0 = time.monotonic()
    client = cluster = None
    try:
        client, cluster = make_client(args.scheduler, args.workers)
        if args.optimize:
            from .optimize import optimize

            best = optimize(
                spec,
                args.out,
                client,
                objective,
                args.direction or "minimize",
                args.trials,
                progress=not args.no_progress,
            )
            print(
                f"best {args.optimize} = {best['value']!r} (trial {best['number']}): "
                f"{best['params_file']}"
            )
            print(f"run it: {rerun_command(spec, Path(best['params_file']))}")
            return 0
        rows = run_sweep(spec, args.out, client, progress=not args.no_progress)
    except KeyboardInterrupt:
        print(
            f"dualarm-sweep: interrupted; finished runs are in {args.out / 'results.csv'}; "
            "the same command resumes",
            file=sys.stderr,
        )
        return 130
    finally:
        if client is not None:
            client.close()
        if cluster is not None:
            cluster.close()
    wall = time.monotonic() - t0
    ok = sum(r["status"] == "ok" for r in rows)
    failed = len(rows) - ok
    print(f"dualarm-sweep: {len(rows)} runs, {ok} ok, {failed} failed, {wall:.1f} s wall")
    if not args.no_summary:
        from .summary import build_summary

        print(f"summary: {build_summary(args.out)}")
    print(f"results: {args.out / 'results.csv'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
