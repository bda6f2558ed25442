"""Where the stable region buzzes: short coupled simulations on the Z-width's (k, b) grid.

A linear margin says whether a small perturbation decays; it cannot say what the quantised
encoders, the sensor's noise and the current limit leave in the hand once it has (a bounded
chatter, a limit cycle at the Nyquist frequency). :func:`buzz_map` runs the nonlinear coupled
loop (:func:`haptic_pin.simulation.simulate`, every imperfection of the config on) at points of
a :class:`~haptic_pin.stability.zwidth.ZWidth` grid the linear analysis calls stable: the
hand presses slowly into the environment (:func:`contact_session`: a minimum-jerk ramp from the
force-free surface to ``depth`` inside, then held), and over the hold the buzz on the hand is
compared with the force-detection threshold (:mod:`haptic_pin.simulation.rendering`'s
``buzz_ratio``, :mod:`haptic_pin.perception`'s threshold). Compute only: the figure is
:func:`haptic_pin.stability.plots.plot_zwidth`'s ``buzz`` argument.

Cost: one short run a point (the defaults: a 0.8 s session, ~0.1 s), so a 5 x 5 map costs a
few seconds, against the Z-width's single linearisation.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from .._threads import single_blas_thread
from ..mechanism import Mechanism
from ..perception import pen_hold_threshold
from ..session import Session, min_jerk
from ..simulation import simulate
from ..taskspace import PAPER_TASK
from .operating import tool_point

__all__ = ["BuzzMap", "buzz_map", "contact_session"]


@dataclass(frozen=True)
class BuzzMap:
    """The buzz on the hand over a (k, b) grid (see the module docstring).

    Arrays over the stiffness ``k`` [N/m] (nk,) and the virtual damping ``b`` [N s/m] (nb,); the
    maps have shape (nk, nb): ``simulated`` (the linear analysis called the point stable, so it
    was run), ``diverged`` (the run left the workspace), ``ratio`` [-] (the handle's vibratory
    displacement over the displacement-detection threshold, the largest over the translation
    rows, the hold's; NaN where not run or diverged), ``band`` [Hz] (the centre of its loudest
    one-third-octave band), ``displacement`` [m] (the peak amplitude of a sinusoid with the
    displacement's power in that band), ``p2p`` [N] (the force error above 30 Hz, peak-to-peak,
    on that axis: the force, reported beside), ``saturated`` [-] (the hold's fraction at the
    current limit). ``depth`` [m], ``ramp`` and ``hold`` [s]: the press; ``threshold``: its name.
    The ratios hold for the config's hand (its ``hand`` record: mass, stiffness, damping).
    """

    k: np.ndarray
    b: np.ndarray
    simulated: np.ndarray
    diverged: np.ndarray
    ratio: np.ndarray
    band: np.ndarray
    p2p: np.ndarray
    saturated: np.ndarray
    depth: float
    ramp: float
    hold: float
    threshold: str
    displacement: np.ndarray | None = None

    @property
    def perceptible(self) -> np.ndarray:
        """Points run whose buzz is above the threshold (ratio > 1), bool (nk, nb)."""
        return self.simulated & ~self.diverged & (np.nan_to_num(self.ratio, nan=0.0) > 1.0)

    def to_dict(self) -> dict:
        clean = lambda a: [[None if not np.isfinite(x) else float(x) for x in row] for row in a]  # noqa: E731
        return {
            "k": self.k.tolist(),
            "b": self.b.tolist(),
            "simulated": self.simulated.tolist(),
            "diverged": self.diverged.tolist(),
            "ratio": clean(self.ratio),
            "band": clean(self.band),
            "p2p": clean(self.p2p),
            "saturated": clean(self.saturated),
            "depth": self.depth,
            "ramp": self.ramp,
            "hold": self.hold,
            "threshold": self.threshold,
            "displacement": None if self.displacement is None else clean(self.displacement),
        }


def contact_session(config, pose, depth: float = 0.002, ramp: float = 0.3, hold: float = 0.5, task=None,
                    clearance: float = 5e-4):
    """A session in which the hand presses slowly into the environment at ``pose`` and holds.

    The hand starts ``clearance`` [m] outside the environment's surface along its normal at the
    pose (a wall's or sphere's; for the urethra, whose tissue pushes back from both sides of the
    path, on the path's force-free line itself), moves along the normal with a minimum-jerk profile
    over ``ramp`` [s] to ``depth`` [m] beyond the pose, then holds for ``hold`` [s] (the rotation
    rows stay the pose's).

    Args:
        pose: task pose [m, rad], shape (n_task,) (e.g. the operating point's).
        task: the device's task (default: the paper's).

    Returns:
        :class:`~haptic_pin.session.Session` at the config's rate.
    """
    task = task or PAPER_TASK
    pose = np.array(pose, dtype=float)
    env = config.environment.for_task(task)
    point = tool_point(task, pose)
    normal = env.contact_normal(point)
    if hasattr(env, "depth"):  # a one-sided wall or sphere: from just outside it
        start = max(float(env.depth(point[None])[0]), 0.0) + clearance
    else:  # the urethra's tissue pushes back from both sides of the path: from the path
        start = 0.0
    end = -depth
    time = np.arange(int(round((ramp + hold) * config.rate)) + 1) / config.rate
    offset = start + (end - start) * min_jerk(time, 0.0, ramp)  # along the outward normal [m]
    poses = np.tile(pose, (len(time), 1))
    poses[:, task.translation] += offset[:, None] * (task.translation_axes @ normal)[None, :]
    return Session(time, poses, f"hand pressing {1e3 * depth:g} mm into the environment over {ramp:g} s")


def buzz_map(config, z, mech=None, k_points: int = 5, b_points: int = 4, depth: float = 0.002,
             ramp: float = 0.3, hold: float = 0.5, settle: float = 0.1, progress=None) -> BuzzMap:
    """The buzz on the hand at a sub-grid of a Z-width's (k, b) points the linear analysis calls
    stable (see the module docstring).

    Args:
        config: the loop's :class:`~haptic_pin.simulation.SimulationConfig` (run in coupled mode,
            closed loop, every imperfection as configured).
        z: the :class:`~haptic_pin.stability.zwidth.ZWidth` (its grid, its spectral radius and
            its pose).
        k_points, b_points: how many of z's k values (k = 0 left out; up to the largest stable
            at some b) and b values, spread evenly.
        depth, ramp, hold: the press (:func:`contact_session`); the buzz is read over the hold
            after ``settle`` [s].
        progress: optional callable(message: str), one call per point run.

    Returns:
        :class:`BuzzMap`.
    """
    mech = mech or Mechanism.default()
    stable_k = np.nonzero((z.radius < 1.0).any(axis=1))[0]  # the k rows stable at some b
    top = int(stable_k.max()) if stable_k.size else len(z.ks) - 1
    ik = _spread(np.arange(1, max(top, 1) + 1), k_points)  # spread over the stable region's k range
    ib = _spread(np.arange(len(z.b)), b_points)
    base = config.replace({"mode": "coupled", "control": "closed", "steady_start": ramp + settle})
    session = contact_session(base, z.pose, depth, ramp, hold, mech.task)
    shape = (len(ik), len(ib))
    simulated, diverged = np.zeros(shape, dtype=bool), np.zeros(shape, dtype=bool)
    ratio, band, p2p, saturated, displacement = (np.full(shape, np.nan) for _ in range(5))
    maps = (ratio, band, p2p, saturated, displacement)
    with single_blas_thread():  # (small matrices: BLAS threads spin on a loaded machine)
        _run_points(base, z, mech, session, ik, ib, simulated, diverged, maps, progress)
    return BuzzMap(z.ks[ik].copy(), z.b[ib].copy(), simulated, diverged, ratio, band, p2p, saturated, depth, ramp,
                   hold, pen_hold_threshold().name, displacement)


def _run_points(base, z, mech, session, ik, ib, simulated, diverged, maps, progress):
    """One coupled run per linearly stable point, its results written into the maps."""
    ratio, band, p2p, saturated, displacement = maps
    for r, i in enumerate(ik):
        for c, j in enumerate(ib):
            if not z.radius[i, j] < 1.0:
                continue
            cfg = dataclasses.replace(base, environment=base.environment.with_gains(float(z.ks[i]), float(z.b[j])))
            loop = simulate(cfg, mech, session).loops["closed_loop"]
            simulated[r, c] = True
            diverged[r, c] = loop.diverged_at is not None
            rendering = loop.rendering
            axis = rendering["buzz_axis"]
            if axis is not None and not diverged[r, c]:
                ratio[r, c] = rendering["buzz_ratio"]
                band[r, c] = rendering["axes"][axis]["buzz_band"]
                p2p[r, c] = rendering["axes"][axis]["hf30_p2p"]
                displacement[r, c] = rendering["axes"][axis]["buzz_displacement"]
                saturated[r, c] = rendering["steady_saturated_fraction"]
            if progress is not None:
                progress(f"buzz at k = {z.ks[i]:g} N/m, b = {z.b[j]:g} N s/m: {ratio[r, c]:.3g} x the threshold")


def _spread(indices: np.ndarray, count: int) -> np.ndarray:
    """``count`` of ``indices`` spread evenly, the first and last included (all if fewer)."""
    if count >= len(indices):
        return indices
    return indices[np.unique(np.round(np.linspace(0, len(indices) - 1, count)).astype(int))]
