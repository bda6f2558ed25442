"""Deadline statistics of a real-time run, from its per-period timestamps.

Each period k the loop records five instants (seconds from t0, the instant of period 0): the
release t_k = k T it waits for, its wake-up, the sample in hand (the device answered), the law
done, the command written. From them:

- lateness = written - t_k: how long after its instant the period's command was out. A period
  *misses its deadline* when its lateness exceeds the device's command window w T (the device
  then holds the previous command for that period);
- wake latency = wake - t_k: the scheduler's share (what cyclictest measures);
- compute = done - sample in: the law tick alone;
- jitter = (written_k - written_(k-1)) - T over consecutive periods: the irregularity the drives
  see, reported as |jitter|.

A period skipped (the loop fell behind and the device went on without its command) missed its
deadline too: ``misses`` counts the late and the skipped periods. Skipped periods and the period
a stop happened in hold no command and are left out of the percentiles.
"""

from __future__ import annotations

import numpy as np

__all__ = ["ON_TIME", "LATE", "NOT_RUN", "SKIPPED", "STOPPED", "TIMES", "deadline_statistics", "percentiles"]

NOT_RUN, ON_TIME, LATE, SKIPPED, STOPPED = 0, 1, 2, 3, 4
"""A period's status in the record (src/rt.cpp)."""
TIMES = ("release", "wake", "ready", "computed", "written")
"""The per-period instants recorded, in order."""
QUANTILES = {"p50": 50.0, "p99": 99.0, "p99.9": 99.9}


def percentiles(x_s: np.ndarray) -> dict:
    """p50, p99, p99.9 and max of durations [s] as microseconds (None for no samples)."""
    x = np.asarray(x_s, dtype=float)
    x = x[np.isfinite(x)] * 1e6
    if x.size == 0:
        return {**dict.fromkeys(QUANTILES), "max": None}
    out = {name: float(np.percentile(x, q)) for name, q in QUANTILES.items()}
    out["max"] = float(x.max())
    return out


def deadline_statistics(times: dict, status: np.ndarray, period: float, window: float) -> dict:
    """The statistics of the module docstring.

    Args:
        times: {name of :data:`TIMES`: (N,) [s] from t0, NaN where not recorded}.
        status: (N,) the periods' statuses.
        period: T [s]. window: the device's command window [s] (the deadline after t_k).

    Returns:
        {"periods", "commanded" (commands written), "misses" (late or skipped), "miss_fraction" (of
        the commanded and skipped), "skipped", "stopped", "deadline_us",
        "lateness_us", "wake_latency_us", "compute_us", "jitter_us"} (percentile tables: p50, p99,
        p99.9, max in microseconds).
    """
    status = np.asarray(status)
    commanded = (status == ON_TIME) | (status == LATE)
    written, release = times["written"], times["release"]
    late = np.where(commanded, written - release, np.nan)
    jitter = np.full(len(status), np.nan)
    both = commanded[1:] & commanded[:-1]
    jitter[1:][both] = np.abs(np.diff(written)[both] - period)
    n, skipped = int(commanded.sum()), int((status == SKIPPED).sum())
    misses = int((status == LATE).sum()) + skipped
    return {
        "periods": int(len(status)),
        "commanded": n,
        "misses": misses,
        "miss_fraction": misses / (n + skipped) if n + skipped else None,
        "skipped": skipped,
        "stopped": int((status == STOPPED).sum()),
        "deadline_us": window * 1e6,
        "lateness_us": percentiles(late),
        "wake_latency_us": percentiles(np.where(commanded, times["wake"] - release, np.nan)),
        "compute_us": percentiles(np.where(commanded, times["computed"] - times["ready"], np.nan)),
        "jitter_us": percentiles(jitter),
    }
