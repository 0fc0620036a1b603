"""Process settings for the 1 kHz services (daq, controller), applied at their start.

CPython hands the GIL between threads every ``sys.getswitchinterval()`` (5 ms by default): a
thread that computes can hold up the bench, acquisition or zenoh callback thread for 5 ms,
i.e. five periods. 0.2 ms bounds that wait below a period. Objects alive at start are moved
out of the garbage collector's reach (``gc.freeze``) so that collections stay short.
"""

from __future__ import annotations

import gc
import sys

SWITCH_INTERVAL_S = 2e-4


def tune_for_realtime() -> None:
    sys.setswitchinterval(SWITCH_INTERVAL_S)
    gc.collect()
    gc.freeze()
