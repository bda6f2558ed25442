"""The paper's five task axes, named once, and their full scale.

Task coordinates and velocities follow :data:`TASK_AXES`: [x, y] of the tool point in WORLD
[m] (the five-bar plane), then rotations about the tool axes X', Y', Z' [rad]. A wrench on those
axes is named by :data:`WRENCH_AXES`: [f_x, f_y] [N] in world, [tau_x', tau_y', tau_z'] [N m] in
the tool frame.
"""

from __future__ import annotations

import numpy as np

__all__ = ["FULL_SCALE", "N_TASK", "TASK_AXES", "WRENCH_AXES"]

TASK_AXES = ("x", "y", "rx", "ry", "rz")
"""The paper's five task directions: translation along world x, y; rotation about X', Y', Z'."""

WRENCH_AXES = tuple(("f" if axis in ("x", "y") else "t") + axis[-1] for axis in TASK_AXES)
"""The wrench components on :data:`TASK_AXES`: ("fx", "fy", "tx", "ty", "tz")."""

N_TASK = len(TASK_AXES)

FULL_SCALE = np.array([4.5, 4.5, 0.150, 0.150, 0.010])
"""Full scale per task axis (the paper's measured peak loads, Sec. 2): 4.5 N along x and y;
150 mN m about X' and Y'; 10 mN m about Z'. Every percentage in haptic-pin is of these.
Read-only."""
FULL_SCALE.setflags(write=False)
