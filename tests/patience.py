"""How long a test waits for an event before it calls it missing: ``patient(s)`` seconds.

``make test`` (tools/suite.py) runs the lockstep stream at nice 19, beside the wall-clock stream:
its graphs get only the CPU the other leaves, so on a slower or busier machine a graph may take
minutes where it takes seconds alone (seen: endpoints of a probe and four controllers unmatched
after 20 s, and no first progress line of a run within 60 s, while another process took a core).
There the suite sets ``DUALARM_TEST_PATIENCE`` (tools.suite.PATIENCE_ENV), and every wait for an
event is that many times as long. It costs nothing when the event comes: a wait ends on it. A
deadline that is itself the property under test (a timeout the code must keep, a rate) never
goes through here; those tests run in the wall-clock stream at factor 1.
"""

import os
import sys

from layout import ROOT

if str(ROOT) not in sys.path:  # tools/ is not a package of the project (as in test_live)
    sys.path.insert(0, str(ROOT))
from tools.suite import PATIENCE_ENV  # noqa: E402

#: The factor on every event wait of this session (1 unless the suite says otherwise).
PATIENCE = float(os.environ.get(PATIENCE_ENV, "1"))
if not PATIENCE >= 1.0:
    raise ValueError(f"{PATIENCE_ENV}={os.environ.get(PATIENCE_ENV)!r}: must be a number >= 1")


def patient(seconds: float) -> float:
    """``seconds`` (s) stretched by this session's PATIENCE (s)."""
    return seconds * PATIENCE
