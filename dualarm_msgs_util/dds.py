"""The environment of an isolated dualarm graph: its own domain, localhost-only discovery, and the
DDS transport. No rclpy.

Transport: Fast DDS's shared-memory transport keeps per-participant ports in ``/dev/shm``; a
process
that is SIGKILLed (the last step of stopping a graph) or SIGSTOPped leaves its ports locked, and a
later participant that reuses such a port can lose every sample of a topic without an error
(eProsima/Fast-DDS#5469, #2811; seen here: a recorder that got no ``/joint_states`` at all after
earlier runs were killed). So the graph uses UDPv4 on loopback only, which no dead process can
corrupt; measured cost: about 7 % of the lockstep wall time (10.3 s instead of 9.7 s for the 4 s
paper run). A ``FASTDDS_BUILTIN_TRANSPORTS`` already set by the user wins.
"""

from __future__ import annotations

import os
from typing import Mapping

#: Fast DDS builtin transports of the graph (``FASTDDS_BUILTIN_TRANSPORTS``).
TRANSPORT = "UDPv4"


def graph_env(domain_id: int, base: Mapping[str, str] | None = None) -> dict[str, str]:
    """``base`` (default ``os.environ``) with ROS_DOMAIN_ID, localhost-only discovery, the
    transport,
    and no static peers."""
    env = dict(os.environ if base is None else base)
    env["ROS_DOMAIN_ID"] = str(int(domain_id))
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env.setdefault("FASTDDS_BUILTIN_TRANSPORTS", TRANSPORT)
    env.pop("ROS_STATIC_PEERS", None)
    return env
