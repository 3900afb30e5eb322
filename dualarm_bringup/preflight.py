"""What ``dualarm-run`` checks before anything starts: the run directory, the domain, the options.

Every check raises :class:`UsageError` with one line naming the option (or file), the key and the
value; ``dualarm-run`` prints it and exits 2 before any process is started or any file written.
No rclpy (the domain probe is a subprocess, :mod:`dualarm_bringup.domain_probe`).

Run directory (``--out``):

* a directory that holds an earlier run (:data:`RUN_MARKERS`) is refused unless ``--overwrite``,
  which clears it first; a non-empty directory that is *not* a run directory is refused even with
  ``--overwrite`` (clearing it could delete someone's files);
* ``--out`` that is a file, or lies under a file, where a directory cannot be created or written
  (no permission, read-only file system), or on a file system with less free space than the run
  needs (:func:`run_bytes`), is refused.

Domain (``--domain-id``): 0..232 (Fast DDS's ports 7400 + 250 d + offsets must stay below 65536),
its discovery ports must be open-able, no other dualarm-run may hold it (a lock file per domain,
held for the whole run) and no participant may be on it (:func:`claim_domain`).
"""

from __future__ import annotations

import errno
import fcntl
import json
import math
import os
import random
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Iterable, Sequence

__all__ = [
    "DOMAIN_MAX",
    "RUN_MARKERS",
    "DomainClaim",
    "PendingClaim",
    "UsageError",
    "check_domain_id",
    "check_out_dir",
    "check_positive",
    "claim_domain",
    "fastdds_ports",
    "prepare_out_dir",
    "run_bytes",
]

#: Largest domain id Fast DDS accepts: its highest port, 7400 + 250 d + 11 + 2 p, must fit 16 bits.
DOMAIN_MAX = 232
#: Files or folders that mark a directory as a dualarm run directory.
RUN_MARKERS = ("run.json", "metrics.json", "summary.json", "report.md", "logs", "bag")
#: Bytes a run writes per control step and controller, measured (time series CSV ~1.4 kB, bag
#: ~2.4 kB, logs), doubled for headroom.
BYTES_PER_STEP = 8 * 1024


class UsageError(ValueError):
    """A bad option value or unusable path: one line, exit 2, before anything starts."""


def check_positive(option: str, value: float | None) -> None:
    if value is not None and not (math.isfinite(value) and value > 0):
        raise UsageError(f"{option} {value!r}: must be a finite number > 0")


# ---- run directory -----------------------------------------------------------------------------


def _is_run_dir(path: Path) -> list[str]:
    return [m for m in RUN_MARKERS if (path / m).exists()] + sorted(
        p.name for p in path.glob("timeseries_*.csv")
    )


def _nearest_existing(path: Path) -> Path:
    p = path
    while not p.exists() and p != p.parent:
        p = p.parent
    return p


def run_bytes(n_steps: int, n_runs: int) -> int:
    """Disk space (bytes), about, that ``n_runs`` runs (controller x plant) of ``n_steps`` need."""
    return int(BYTES_PER_STEP * (n_steps + 1) * n_runs + 16 * 2**20)


def check_out_dir(out: Path, *, overwrite: bool = False, need_bytes: int = 0) -> None:
    """UsageError unless ``out`` can become this run's directory (see the module docstring)."""
    out = Path(out)
    opt = f"--out {out}"
    if out.exists() and not out.is_dir():
        raise UsageError(f"{opt}: is a file, not a directory")
    base = _nearest_existing(out.absolute())
    if not base.is_dir():
        raise UsageError(f"{opt}: {base} is a file, not a directory")
    if out.is_dir():
        try:
            entries = [p.name for p in out.iterdir()]
        except OSError as exc:
            raise UsageError(f"{opt}: cannot list it: {exc.strerror}") from None
        if entries:
            markers = _is_run_dir(out)
            if not markers:
                raise UsageError(
                    f"{opt}: not empty and not a dualarm run directory ({len(entries)} entries, "
                    f"e.g. {sorted(entries)[0]!r}); choose another --out"
                )
            if not overwrite:
                raise UsageError(
                    f"{opt}: holds an earlier run ({', '.join(markers[:3])}); give --overwrite to "
                    "replace it, or choose another --out"
                )
    # Can we create and write there? (Root passes every permission check, so try it for real.)
    probe_dir = out if out.is_dir() else base
    try:
        fd, tmp = tempfile.mkstemp(prefix=".dualarm-write-test-", dir=probe_dir)
        os.close(fd)
        os.unlink(tmp)
    except OSError as exc:
        why = {
            errno.EACCES: "no permission to write",
            errno.EPERM: "no permission to write",
            errno.EROFS: "read-only file system",
            errno.ENOSPC: "no space left",
        }.get(exc.errno, exc.strerror)
        raise UsageError(f"{opt}: cannot write in {probe_dir}: {why}") from None
    if need_bytes:
        free = shutil.disk_usage(probe_dir).free
        if free < need_bytes:
            raise UsageError(
                f"{opt}: {free / 2**20:.1f} MiB free on its file system, the run needs about "
                f"{need_bytes / 2**20:.0f} MiB"
            )


def prepare_out_dir(out: Path, *, overwrite: bool, argv: Sequence[str]) -> None:
    """Create ``out`` (cleared first when it holds an earlier run and ``overwrite``) and mark it
    as a run directory (``run.json``: command line, start time, pid). After
    :func:`check_out_dir`."""
    out = Path(out)
    if out.is_dir() and overwrite and _is_run_dir(out):
        for p in out.iterdir():
            if p.is_dir() and not p.is_symlink():
                shutil.rmtree(p)
            else:
                p.unlink()
    out.mkdir(parents=True, exist_ok=True)
    (out / "run.json").write_text(
        json.dumps(
            {
                "argv": list(argv),
                "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
                "pid": os.getpid(),
            },
            indent=1,
        )
        + "\n"
    )


# ---- domain ------------------------------------------------------------------------------------


def fastdds_ports(domain: int) -> dict[str, int]:
    """Fast DDS's well-known ports of ``domain`` (RTPS defaults: PB 7400, DG 250, d0 0, d1 10,
    d2 1, d3 11; participant 0 for the unicast ones)."""
    base = 7400 + 250 * int(domain)
    return {
        "discovery multicast": base,
        "user multicast": base + 1,
        "discovery unicast": base + 10,
        "user unicast": base + 11,
    }


def _can_bind_udp(port: int) -> str | None:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        s.setsockopt(
            socket.SOL_SOCKET, socket.SO_REUSEADDR, 1
        )  # Fast DDS shares the multicast ports so
        s.bind(("127.0.0.1", port))
        return None
    except OSError as exc:
        return exc.strerror
    finally:
        s.close()


def check_domain_id(domain: int, option: str = "--domain-id") -> None:
    """0..:data:`DOMAIN_MAX` and its discovery ports can be opened (UsageError otherwise)."""
    if isinstance(domain, bool) or not isinstance(domain, int) or not 0 <= domain <= DOMAIN_MAX:
        raise UsageError(
            f"{option} {domain!r}: must be an integer 0..{DOMAIN_MAX} (Fast DDS opens UDP ports "
            f"7400 + 250 x id and up; above {DOMAIN_MAX} they pass 65535)"
        )
    for what, port in fastdds_ports(domain).items():
        if "multicast" in what:
            err = _can_bind_udp(port)
            if err:
                raise UsageError(
                    f"{option} {domain}: Fast DDS cannot open its {what} port {port}: {err}"
                )


#: The domain ids dualarm-run chooses from when none is given.
CANDIDATES = range(100, 200)


class DomainClaim:
    """A domain held by this run: the lock file stays locked (flock) until :meth:`release`."""

    def __init__(self, domain: int, fh):
        self.domain, self._fh = domain, fh

    def release(self) -> None:
        if self._fh is not None:
            self._fh.close()
            self._fh = None


def _lock_path(domain: int) -> Path:
    d = Path(tempfile.gettempdir()) / "dualarm-domains"
    d.mkdir(exist_ok=True)
    return d / f"{domain}.lock"


def _try_lock(domain: int):
    fh = open(_lock_path(domain), "a+")
    try:
        fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        fh.seek(0)
        holder = fh.read().strip()
        fh.close()
        return None, holder
    fh.seek(0)
    fh.truncate()
    fh.write(f"{os.getpid()}\n")
    fh.flush()
    return fh, None


class _Probe:
    """A domain probe subprocess listening in the background (:func:`probe_domain` waits for it
    at once, :class:`PendingClaim` later)."""

    def __init__(self, domain: int, env: dict, wait_s: float | None = None):
        cmd = [sys.executable, "-m", "dualarm_bringup.domain_probe", str(domain)]
        if wait_s is not None:
            cmd += ["--wait-s", str(wait_s)]
        self.domain = domain
        self.proc = subprocess.Popen(
            cmd,
            env=dict(env, ROS_DOMAIN_ID=str(domain)),
            stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )

    def result(self, timeout_s: float = 60.0) -> list[str]:
        """The ROS nodes the probe saw on the domain."""
        try:
            out, err = self.proc.communicate(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self.cancel()
            raise RuntimeError(f"domain probe of {self.domain} did not answer in {timeout_s:g} s")
        if self.proc.returncode != 0:
            raise RuntimeError(
                f"domain probe failed ({self.proc.returncode}): {err.strip().splitlines()[-1:]}"
            )
        return json.loads(out.strip().splitlines()[-1])[str(self.domain)]

    def cancel(self) -> None:
        """Stop the probe: SIGINT, so that its participant leaves the domain cleanly (a killed
        one can leave its shared-memory ports locked, :mod:`dualarm_msgs_util.dds`)."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.communicate(timeout=5.0)
                return
            except subprocess.TimeoutExpired:
                self.proc.kill()
        self.proc.communicate()


def probe_domain(domain: int, env: dict, wait_s: float | None = None) -> list[str]:
    """ROS nodes seen on ``domain`` (a probe subprocess with the graph's environment)."""
    return _Probe(domain, env, wait_s).result()


class PendingClaim:
    """:func:`claim_domain`, begun: the domain's lock taken and its probe listening while the
    caller goes on (``dualarm-run`` reads and checks its files meanwhile). :meth:`finish` gives the
    :class:`DomainClaim` or raises what :func:`claim_domain` would have, in the same order after
    the caller's own errors; :meth:`cancel` gives the domain back."""

    def __init__(self, domain, env_for, wait_s=None):
        self.domain, self.env_for, self.wait_s = domain, env_for, wait_s
        self._fh = self._probe = None
        self._error: UsageError | None = None
        if domain is None:  # a free-looking candidate; finish() searches on if it is busy
            fh = None
            for d in random.sample(CANDIDATES, len(CANDIDATES)):
                fh, _ = _try_lock(d)
                if fh is not None:
                    break
            if fh is None:
                return
        else:
            d = domain
            try:
                check_domain_id(d)
            except UsageError as exc:
                self._error = exc
                return
            fh, holder = _try_lock(d)
            if fh is None:
                self._error = UsageError(
                    f"--domain-id {d}: in use by another dualarm-run (pid {holder or '?'})"
                )
                return
        self._fh, self._d = fh, d
        self._probe = _Probe(d, env_for(d), wait_s)

    def finish(self) -> DomainClaim:
        """Wait for the probe; the claim, or UsageError (the domain busy, or not usable)."""
        if self._error is not None:
            raise self._error
        if self._probe is None:  # no candidate could be locked here: the full search
            return claim_domain(None, self.env_for, wait_s=self.wait_s)
        probe, fh, self._probe, self._fh = self._probe, self._fh, None, None
        try:
            seen = probe.result()
        except BaseException:  # also Ctrl-C while it listens
            probe.cancel()
            fh.close()
            raise
        if not seen:
            return DomainClaim(self._d, fh)
        fh.close()
        if self.domain is None:  # taken since the lock was free: try the other candidates
            return claim_domain(None, self.env_for, wait_s=self.wait_s)
        raise UsageError(
            f"--domain-id {self._d}: not free, {len(seen)} ROS nodes are on it "
            f"({', '.join(seen[:4])}{', ...' if len(seen) > 4 else ''}); choose another id"
        )

    def cancel(self) -> None:
        if self._probe is not None:
            self._probe.cancel()
            self._probe = None
        if self._fh is not None:
            self._fh.close()
            self._fh = None


def claim_domain(
    domain: int | None,
    env_for,
    candidates: Iterable[int] = CANDIDATES,
    wait_s: float | None = None,
) -> DomainClaim:
    """Hold a free domain for this run: ``domain`` (UsageError when another dualarm-run holds it or
    any participant is on it) or, when None, the first free one of ``candidates`` (shuffled).
    ``env_for(d)`` is the graph environment of domain d (the probe discovers as the graph will)."""
    if domain is not None:
        return PendingClaim(domain, env_for, wait_s).finish()
    cands = list(candidates)
    random.shuffle(cands)
    tried = []
    for d in cands:
        fh, _ = _try_lock(d)
        if fh is None:
            continue
        if not probe_domain(d, env_for(d), wait_s):
            return DomainClaim(d, fh)
        fh.close()
        tried.append(d)
        if len(tried) >= 8:
            break
    raise UsageError(
        f"--domain-id: no free domain found (tried {', '.join(map(str, tried)) or 'none'}); "
        "give one with --domain-id"
    )
