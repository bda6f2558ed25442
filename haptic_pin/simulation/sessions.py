"""The session a configuration asks for: its CSV file or the environment's generated motion.

Below the runner (which simulates it) and the predictive analysis (which linearises at one of its
samples), so that neither imports the other for it.
"""

from __future__ import annotations

import warnings

import numpy as np

from ..config import SimulationConfig
from ..exceptions import HapticWarning
from ..session import Session, generate_session, load_session_csv
from ..taskspace import PAPER_TASK
from .checks import check_memory

__all__ = ["make_session"]


def make_session(config: SimulationConfig, task=None) -> Session:
    """The session a config asks for: its CSV file (whole, or cut to a given ``duration`` with a
    :class:`~haptic_pin.exceptions.HapticWarning`) or a generated one (the environment's: the
    insertion along the urethra path, a probe of a wall or sphere).

    Args:
        task: the device's task space (default: the paper's).

    Raises:
        SessionError: the file is unreadable or malformed.
        ConfigError: the run would not fit in memory (:func:`~.checks.check_memory`).
    """
    sc = config.session
    if sc.file is not None:
        session = load_session_csv(sc.file, None if task is None or task.is_paper else task)
        check_memory(min(session.duration, config.duration or np.inf), config.rate)
        if sc.duration is not None and session.duration > sc.duration:
            warnings.warn(
                f"the session file {sc.file} lasts {session.duration:g} s; only its first {sc.duration:g} s are run "
                "(session.duration)",
                HapticWarning,
                stacklevel=2,
            )
            keep = session.time <= sc.duration + 1e-12
            session = Session(session.time[keep], session.pose[keep], session.source)
        return session
    check_memory(config.duration, config.rate)
    if config.environment.type != "urethra":
        return config.environment.generate_session(config.duration, config.rate, config.seed, sc, task or PAPER_TASK)
    return generate_session(
        config.duration, config.rate, config.seed, config.environment.path, wander=sc.wander, roll=sc.roll, tilt=sc.tilt
    )
