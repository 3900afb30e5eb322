"""``make soak``: memory of long runs (issue 11). Not a test.

    python -m tools.soak [--t-end 600] [--modes composed,separate] [--scenario paper] [--out DIR]
                         [--record]

Runs ``dualarm-run`` (lockstep, paper plant, PI+PD, no report) for ``--t-end`` seconds of sim
time per mode and samples the resident set size (``VmRSS`` of ``/proc/<pid>/status``) of
``dualarm-run`` and of every process it started, once a second, with the sim time the run has
reached (its progress bar). The figure of merit per process: the largest RSS after the first
minute of sim time minus the RSS at that minute (acceptance: < 10 MiB). Results go to
``DIR/soak.json`` and a table on stdout.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

_PROGRESS = re.compile(r"(\d+\.\d\d)/\d+\.\d\d s sim")
#: Sim time (s) after which the growth is measured.
WARMUP_S = 60.0
LIMIT_MIB = 10.0


def rss_kib(pid: int) -> int | None:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    except OSError:
        return None
    return None


def children(pid: int) -> dict[int, str]:
    out = {}
    for e in os.listdir("/proc"):
        if not e.isdigit():
            continue
        try:
            stat = Path(f"/proc/{e}/stat").read_text()
            ppid = int(stat.rsplit(")", 1)[1].split()[1])
            if ppid == pid:
                cmd = Path(f"/proc/{e}/cmdline").read_bytes().split(b"\0")
                name = next((c.decode() for c in cmd if c.startswith(b"__node:=")), None)
                if name:
                    name = name.split(":=", 1)[1]
                else:
                    name = " ".join(c.decode() for c in cmd[1:3])
                out[int(e)] = name
        except (OSError, ValueError, IndexError):
            continue
    return out


def soak(
    mode: str,
    t_end: float,
    out: Path,
    record: bool,
    domain: int | None = None,
    scenario: str = "paper",
) -> dict:
    run_dir = out / f"run_{mode}"
    cmd = [
        str(Path(sys.executable).parent / "dualarm-run"),
        "--scenario",
        scenario,
        "--plant",
        "paper",
        "--controller",
        "pi_pd",
        "--t-end",
        repr(t_end),
        "--out",
        str(run_dir),
        "--overwrite",
        "--no-report",
    ]
    if mode == "composed":
        cmd.append("--composed")
    if domain is not None:
        cmd += ["--domain-id", str(domain)]
    if not record:
        cmd.append("--no-record")
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    sim = [0.0]
    err: list[str] = []

    def read_err():
        buf = ""
        while ch := p.stderr.read(1):
            buf = (buf + ch)[-300:]
            err.append(ch)
            m = _PROGRESS.findall(buf)
            if m:
                sim[0] = float(m[-1])

    threading.Thread(target=read_err, daemon=True).start()
    samples: dict[str, list[tuple[float, float, int]]] = {}  # name -> (wall s, sim s, KiB)
    t0 = time.monotonic()
    try:
        while p.poll() is None:
            procs = {p.pid: "dualarm-run", **children(p.pid)}
            for pid, name in procs.items():
                kib = rss_kib(pid)
                if kib is not None:
                    samples.setdefault(name, []).append((time.monotonic() - t0, sim[0], kib))
            time.sleep(1.0)
    except KeyboardInterrupt:
        p.send_signal(signal.SIGINT)
        p.wait(60)
        raise
    out_text = p.stdout.read()
    result = {
        "mode": mode,
        "scenario": scenario,
        "t_end_s": t_end,
        "exit_code": p.returncode,
        "record": record,
        "wall_s": time.monotonic() - t0,
        "processes": {},
    }
    if p.returncode != 0:
        result["stderr_tail"] = "".join(err)[-2000:]
    for name, ss in samples.items():
        after = [s for s in ss if s[1] >= WARMUP_S]
        if not after:
            continue
        base = after[0][2]
        peak = max(s[2] for s in after)
        result["processes"][name] = {
            "rss_at_warmup_MiB": round(base / 1024, 2),
            "rss_peak_after_MiB": round(peak / 1024, 2),
            "growth_after_warmup_MiB": round((peak - base) / 1024, 2),
            "rss_first_MiB": round(ss[0][2] / 1024, 2),
            "samples": len(ss),
        }
    result["stdout_tail"] = out_text[-500:]
    return result


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="soak", description=__doc__.split("\n\n")[0])
    ap.add_argument("--t-end", type=float, default=600.0, help="sim time per run (s)")
    ap.add_argument("--modes", default="composed,separate")
    ap.add_argument(
        "--scenario", default="paper", help="params/scenarios name (paper_1khz: half the steps)"
    )
    ap.add_argument("--out", type=Path, default=Path("results/soak"))
    ap.add_argument("--record", action="store_true", help="record a bag too")
    ap.add_argument("--domain-id", type=int, default=None, help="default: a free one")
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    results = []
    for mode in args.modes.split(","):
        with tempfile.TemporaryDirectory() as tmp:
            r = soak(mode, args.t_end, Path(tmp), args.record, args.domain_id, args.scenario)
        results.append(r)
        print(f"{mode}: exit {r['exit_code']}, {r['wall_s']:.0f} s wall for {args.t_end:g} s sim")
        head = f"  {'process':<26} {'RSS at 60 s sim MiB':>20} {'peak after MiB':>15}"
        print(head + f" {'growth MiB':>11}")
        for name, d in sorted(r["processes"].items()):
            print(
                f"  {name:<26} {d['rss_at_warmup_MiB']:>20.1f} {d['rss_peak_after_MiB']:>15.1f} "
                f"{d['growth_after_warmup_MiB']:>11.2f}"
            )
    (args.out / "soak.json").write_text(json.dumps(results, indent=1) + "\n")
    bad = [
        (r["mode"], n)
        for r in results
        for n, d in r["processes"].items()
        if d["growth_after_warmup_MiB"] >= LIMIT_MIB
    ]
    ok = all(r["exit_code"] == 0 for r in results) and not bad
    print(
        f"soak: {'ok' if ok else 'NOT ok'}"
        + (f" (growth >= {LIMIT_MIB} MiB: {bad})" if bad else "")
    )
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
