"""The environment of an isolated dualarm graph: its own domain, localhost-only discovery, and the
DDS transport. No rclpy.

Transport, as measured (the receive threads each process starts, ``/proc/<pid>/task/*/comm``):
with localhost-only discovery (``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``), rmw_fastrtps sets the
participant's transports itself, UDPv4 on 127.0.0.1 and shared memory, and the
``FASTDDS_BUILTIN_TRANSPORTS=UDPv4`` set here has no effect. Every node of a graph has
``dds.shm.*`` threads, and they carry the data: 0.1-0.4 CPU-s each in a 4 s lockstep run, against
0.01 on ``dds.udp.*``. The setting was meant to keep the graph off shared memory, whose ports a
SIGKILLed or SIGSTOPped process can leave locked, so that a later participant on such a port loses
every sample of a topic without an error (eProsima/Fast-DDS#5469, #2811). The graph runs over
shared memory all the same; its stop ends every node with SIGINT first. Whether the rare 30 s
without repair of the recorder-stall test (it SIGSTOPs the recorder) is this hazard is not known.
A ``FASTDDS_BUILTIN_TRANSPORTS`` already set by the user is kept.
"""

from __future__ import annotations

import os
from typing import Mapping

#: Fast DDS builtin transports asked for (``FASTDDS_BUILTIN_TRANSPORTS``); no effect with the
#: localhost discovery range (module doc).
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
