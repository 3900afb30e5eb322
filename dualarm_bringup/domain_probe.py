"""Who is on a DDS domain? A short-lived participant per domain lists the ROS nodes it discovers.

    python -m dualarm_bringup.domain_probe [--wait-s S] DOMAIN [DOMAIN ...]

Prints one JSON object ``{"<domain>": ["/ns/node", ...], ...}`` on stdout. The orchestrator (which
does not import rclpy) runs it before it starts a graph, so that a run never shares its domain with
another graph (:func:`dualarm_bringup.preflight.claim_domain`; ``dualarm-run`` lets it listen
while it checks its files, :class:`~dualarm_bringup.preflight.PendingClaim`). Discovery is
localhost-only with the graph's transport (the caller's environment,
:func:`dualarm_msgs_util.dds.graph_env`).

How soon a graph already on the domain shows up, measured on the idle machine (a node of one
process on the domain, the probe started 10 times with a 10 s window, returning at the first
node): after 0.29-0.65 s in eight tries, 2.0 s and 3.3 s in the other two. Its topics show up no
sooner. So the default window, ``--wait-s`` (:data:`WAIT_S`, 1.5 s), misses a busy domain about
one time in five; such a run fails at the first foreign publisher on one of its topics, naming
it (the guard, :mod:`dualarm_msgs_util.guard`; ``tests/bringup/test_faults.py``). The probe
returns early once every domain showed a node, so a longer window costs nothing when the domain
is taken and its length when it is free: ``DUALARM_DOMAIN_PROBE_WAIT_S=4`` in the environment
covers the slowest of the ten tries, at 4 s a run.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

__all__ = ["WAIT_S", "main", "probe"]

#: How long the probe listens for participants (s).
WAIT_S = float(os.environ.get("DUALARM_DOMAIN_PROBE_WAIT_S", "1.5"))


def probe(domains, wait_s: float = WAIT_S) -> dict[int, list[str]]:
    """{domain: sorted node names seen} after listening ``wait_s`` on every domain at once."""
    import rclpy
    from rclpy.context import Context
    from rclpy.node import Node
    from rclpy.signals import SignalHandlerOptions

    ctxs, nodes = {}, {}
    try:
        for d in domains:
            ctx = ctxs[d] = Context()
            rclpy.init(
                args=[],
                context=ctx,
                domain_id=int(d),
                signal_handler_options=SignalHandlerOptions.NO,
            )
            nodes[d] = Node(
                "_dualarm_domain_probe",
                context=ctx,
                start_parameter_services=False,
                enable_rosout=False,
            )
        seen: dict[int, list[str]] = {}
        deadline = time.monotonic() + wait_s
        while True:
            for d, n in nodes.items():
                names = sorted(
                    f"{ns.rstrip('/')}/{name}"
                    for name, ns in n.get_node_names_and_namespaces()
                    if name != "_dualarm_domain_probe"
                )
                seen[d] = names
            if time.monotonic() >= deadline or all(seen.values()):
                return seen
            time.sleep(0.05)
    finally:
        for d, n in nodes.items():
            n.destroy_node()
        for ctx in ctxs.values():
            rclpy.try_shutdown(context=ctx)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="domain_probe", description=__doc__.split("\n\n")[0])
    p.add_argument("domains", type=int, nargs="+")
    p.add_argument("--wait-s", type=float, default=WAIT_S)
    args = p.parse_args(argv)
    print(json.dumps({str(d): v for d, v in probe(args.domains, args.wait_s).items()}), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
