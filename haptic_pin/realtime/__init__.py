"""Run the law in real time against a device (``haptic run``): :func:`run_realtime`.

:mod:`.run` runs it (the compiled loop on its own thread, the watchdog), :mod:`.result` is what it
returns, :mod:`.stats` its deadline statistics, :mod:`.output` its result folder. The device
interface and its adapters are :mod:`haptic_pin.device`.
"""

from ..config import RealtimeConfig
from .output import PATTERNS, write_realtime_results
from .result import EXIT_CODES, STOPS, RealtimeResult
from .run import MAX_RATE, check_run, default_cpus, run_realtime
from .stats import deadline_statistics

__all__ = [
    "EXIT_CODES",
    "MAX_RATE",
    "PATTERNS",
    "STOPS",
    "RealtimeConfig",
    "RealtimeResult",
    "check_run",
    "deadline_statistics",
    "default_cpus",
    "run_realtime",
    "write_realtime_results",
]
