"""Drawing a mechanism in its plane (matplotlib): every body as a segment from its joint to its
children's joints, the loop-closure links, the tool frame's X' axis and the tool tip.

Generic over the URDF tree: nothing here knows the five-bar.
"""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
import pinocchio as pin

__all__ = ["draw_mechanism"]


def draw_mechanism(mech, q_ind, ax=None, color="C0", label: str | None = None, plane=(0, 1)):
    """Draw the mechanism at q_ind projected on a world plane (default x-y) [m -> mm].

    Args:
        mech: a :class:`~haptic_pin.mechanism.Mechanism`.
        q_ind: independent coordinates [rad], shape (n_ind,).
        ax: matplotlib Axes (default: a new figure).
        plane: the two world axes to draw.

    Returns:
        the Axes.
    """
    if ax is None:
        _, ax = plt.subplots(figsize=(5, 5))
    model = mech.model
    q = mech.full_configuration(q_ind)
    data = model.createData()
    pin.forwardKinematics(model, data, q)
    pin.updateFramePlacements(model, data)
    i, j = plane
    origin = lambda joint: 1e3 * data.oMi[joint].translation[[i, j]]  # noqa: E731
    segments = []
    for joint in range(1, model.njoints):
        parent = model.parents[joint]
        start = origin(parent) if parent > 0 else 1e3 * data.oMi[joint].translation[[i, j]]
        segments.append((start, origin(joint)))
    for frame in model.frames:
        if frame.type == pin.FrameType.BODY and frame.name in {n for pair in mech.loop_links for n in pair}:
            segments.append(
                (origin(frame.parentJoint), 1e3 * data.oMf[model.getFrameId(frame.name)].translation[[i, j]])
            )
    for k, (a, b) in enumerate(segments):
        ax.plot([a[0], b[0]], [a[1], b[1]], "-", color=color, lw=2.0, label=label if k == 0 else None)
    joints = np.array([origin(joint) for joint in range(1, model.njoints)])
    ax.plot(joints[:, 0], joints[:, 1], "o", color=color, ms=4, mfc="white")
    position, rotation = mech.tool_pose(q_ind)
    tip = mech.tip_position(q_ind)
    ax.plot([1e3 * position[i], 1e3 * tip[i]], [1e3 * position[j], 1e3 * tip[j]], "-", color="0.3", lw=3.0, alpha=0.6)
    axis = 15.0 * rotation[[i, j], 0]
    ax.annotate(
        "",
        xy=1e3 * position[[i, j]] + axis,
        xytext=1e3 * position[[i, j]],
        arrowprops={"arrowstyle": "->", "color": "k"},
    )
    names = "xyz"
    ax.set_xlabel(f"{names[i]} [mm]")
    ax.set_ylabel(f"{names[j]} [mm]")
    ax.set_aspect("equal")
    return ax
