"""The views a user asks for: a mechanism at a pose, a recorded run; and :class:`ViewPage`, the
drawn page (written to a file, served on the loopback, or shown inline in Jupyter).

Each function builds a :class:`~haptic_pin.view.scene.ViewScene` (the numbers) and wraps it in a
:class:`ViewPage`, which draws it (:mod:`haptic_pin.view.draw`) when its HTML is first asked for.
"""

from __future__ import annotations

import html
import os
import tempfile
import warnings
from pathlib import Path

import numpy as np

from ..environment import VirtualEnvironment
from ..exceptions import ConfigError, HapticWarning, OutputError, ResultError, WorkspaceError
from ..mechanism import Mechanism
from .draw import page_html, serve
from .recording import Recording, read_result
from .scene import ViewScene, build_scene, frame_samples, saturated_frames

__all__ = [
    "REPLAY_TOLERANCE",
    "ViewPage",
    "check_html_destination",
    "loop_view",
    "mechanism_view",
    "recording_view",
    "result_view",
]

REPLAY_TOLERANCE = 1e-6
"""[m] In a replay the device's joint angles are the session's inverse kinematics: the tool point
of the mechanism given must follow the session's translation rows to within this, or the folder
was recorded on another geometry."""


class ViewPage:
    """A view: its :attr:`scene` (the numbers) and its self-contained HTML page (:attr:`html`,
    drawn on first use). In Jupyter it shows inline (the page in an iframe's ``srcdoc``: no
    server, no network)."""

    def __init__(self, scene: ViewScene, play: bool = True, height: int = 420):
        self.scene = scene
        self.play = play
        self.height = height
        self._html: str | None = None

    @property
    def html(self) -> str:
        """The page: meshcat's viewer and the scene, one HTML text that loads nothing."""
        if self._html is None:
            self._html = page_html(self.scene, play=self.play)
        return self._html

    def write(self, path, force: bool = False) -> Path:
        """Write the page to ``path`` whole or not at all (a temporary file beside it, renamed).

        Raises:
            ConfigError: ``path`` is a folder, or exists and ``force`` is False.
            OutputError: its folder is missing or cannot be written.
        """
        destination = check_html_destination(path, force)
        text = self.html
        try:
            descriptor, temporary = tempfile.mkstemp(prefix=f".{destination.name}.", suffix=".tmp",
                                                     dir=destination.parent)
        except OSError as exc:
            raise OutputError(f"cannot write {path}: {exc.strerror or exc}", str(path)) from None
        try:
            with os.fdopen(descriptor, "w", encoding="utf-8") as stream:
                stream.write(text)
            os.replace(temporary, destination)
        except BaseException as exc:
            Path(temporary).unlink(missing_ok=True)
            if isinstance(exc, OSError):
                raise OutputError(f"cannot write {path}: {exc.strerror or exc}", str(path)) from None
            raise
        return destination

    def serve(self, port: int = 0):
        """A server of the page on 127.0.0.1 (:func:`haptic_pin.view.draw.serve`); not started."""
        return serve(self.html, port)

    def _repr_html_(self) -> str:
        return (f'<iframe srcdoc="{html.escape(self.html, quote=True)}" '
                f'style="width: 100%; height: {int(self.height)}px; border: none"></iframe>')

    def __repr__(self) -> str:
        s = self.scene
        return f"ViewPage({s.title or 'view'!r}, {s.n_frames} frame(s), {len(s.joint_names)} joints)"


def check_html_destination(path, force: bool = False) -> Path:
    """Check, before anything is computed, that a page can be written to ``path``: a file in
    an existing folder that accepts a new file (tried), not a folder, not an existing file unless
    ``force``.

    Raises:
        ConfigError: ``path`` is a folder, or exists and ``force`` is False.
        OutputError: its folder is missing or cannot be written.
    """
    destination = Path(path)
    if destination.is_dir():
        raise ConfigError(f"{path} is a folder: give a file name for the page", "html")
    if destination.exists() and not force:
        raise ConfigError(f"{path} exists; use --force to replace it", "html")
    folder = destination.parent
    if not folder.is_dir():
        raise OutputError(f"cannot write {path}: its folder {folder} does not exist", str(path))
    try:
        descriptor, probe = tempfile.mkstemp(prefix=f".{destination.name}.", suffix=".tmp", dir=folder)
    except OSError as exc:
        raise OutputError(f"cannot write {path}: {exc.strerror or exc}", str(path)) from None
    os.close(descriptor)
    os.unlink(probe)
    return destination


def _default_environment(mech):
    """The paper's device gets its urethra path; other mechanisms no environment."""
    if mech.task.is_paper:
        return VirtualEnvironment()
    return None


def mechanism_view(mech, q_ind=None, *, pose=None, environment="auto", title: str | None = None) -> ViewPage:
    """A mechanism at one pose, its loops closed.

    Args:
        mech: the :class:`~haptic_pin.Mechanism`.
        q_ind: independent joint angles [rad or m], shape (n_ind,) (default: home).
        pose: a task pose instead ([m], [rad], shape (n_task,); see
            :meth:`Mechanism.task_coordinates <haptic_pin.Mechanism.task_coordinates>`), reached
            by inverse kinematics.
        environment: an environment to draw, None, or "auto" (the urethra path for the paper's
            task, else none).
        title: a caption (default: the URDF's file name).

    Raises:
        LoopClosureError: the pose is out of reach or the loops do not close at ``q_ind``.
        WorkspaceError: ``q_ind`` is outside the joint limits, or the pose is reached only there.
    """
    if q_ind is not None and pose is not None:
        raise ConfigError("give joint angles or a pose, not both", "pose")
    if pose is not None:
        q_ind = mech.inverse_kinematics(pose)
    elif q_ind is None:
        q_ind = mech.home
    else:
        q_ind = mech._q_ind(q_ind)
        if not mech.within_limits(q_ind):
            limits = zip(mech.independent_joints, q_ind, mech.lower_limits, mech.upper_limits)
            outside = [name for name, value, lo, hi in limits if not lo <= value <= hi]
            raise WorkspaceError(f"joint angles {np.round(q_ind, 4).tolist()} are outside the limits of "
                                 f"{', '.join(outside)}", tuple(outside))
    if environment == "auto":
        environment = _default_environment(mech)
    name = Path(mech.urdf_path).name
    return ViewPage(build_scene(mech, q_ind, environment=environment, title=name if title is None else title))


def _check_mechanism(mech, joints, wrench_axes, where: str) -> None:
    """A run's joints and wrench axes must be the mechanism's."""
    if tuple(joints) != tuple(mech.independent_joints) or tuple(wrench_axes) != tuple(mech.task.wrench_axes):
        raise ResultError(
            f"recorded on another mechanism (joints {', '.join(joints)}; wrench axes {', '.join(wrench_axes)}) than "
            f"the one given (joints {', '.join(mech.independent_joints)}; wrench axes "
            f"{', '.join(mech.task.wrench_axes)}): give the mechanism it ran on (--urdf/--loops)",
            where,
        )


def recording_view(recording: Recording, mech, *, fps: float = 30.0, max_frames: int = 3000,
                   environment="run", play: bool = True) -> ViewPage:
    """A recorded run animated: the device's joint angles (decimated, :func:`frame_samples`),
    the desired and rendered force at the tool, the frames whose samples saturated a drive.

    Args:
        recording: from :func:`read_result`.
        mech: the mechanism it was recorded on.
        fps, max_frames: the decimation (:func:`~haptic_pin.view.scene.frame_samples`).
        environment: "run" (the run's), another environment, or None.

    Raises:
        ResultError: the run was made on another mechanism (other joints or wrench axes, or in a
            replay a tool point that does not follow the session by :data:`REPLAY_TOLERANCE`).
    """
    _check_mechanism(mech, recording.joints, recording.wrench_axes, recording.path)
    finite = np.all(np.isfinite(recording.q), axis=1)
    last = len(finite) if finite.all() else int(np.argmin(finite))
    if last == 0:
        raise ResultError("the run holds no finite joint angles to show", recording.path)
    if last < len(finite):
        warnings.warn(f"the run diverged at t = {recording.time[last]:.4g} s: the view stops at "
                      f"t = {recording.time[last - 1]:.4g} s", HapticWarning, stacklevel=2)
    samples = frame_samples(recording.time[:last], fps, max_frames)
    environment = recording.environment if environment == "run" else environment
    title = f"{Path(mech.urdf_path).name}: {recording.law}" + (f", {recording.mode}" if recording.mode else "")
    title += f" ({Path(recording.path).name})" if recording.path else ""
    scene = build_scene(
        mech,
        recording.q[samples],
        recording.time[samples],
        samples,
        environment=environment,
        f_des=recording.f_des[samples],
        f_user=recording.f_user[samples],
        saturated=saturated_frames(recording.saturated[:last], samples),
        title=title,
    )
    if recording.mode == "replay":
        _check_replay(mech, scene, recording.session_pose[samples], recording.path)
    return ViewPage(scene, play=play)


def _check_replay(mech, scene: ViewScene, poses, where: str) -> None:
    task = mech.task
    if len(task.translation) == 0:
        return
    reached = scene.tool_positions @ task.translation_axes.T
    gap = float(np.max(np.abs(reached - poses[:, task.translation])))
    if gap > REPLAY_TOLERANCE:
        raise ResultError(
            f"recorded on another mechanism: in this replay the tool of the one given is {gap:.3g} m off the "
            "session's path (a mechanism of the same joints but another geometry): give the mechanism it ran on",
            where,
        )


def result_view(folder, mech=None, *, law: str | None = None, fps: float = 30.0, max_frames: int = 3000,
                play: bool = True) -> ViewPage:
    """:func:`recording_view` of a result folder (:func:`read_result`); ``mech`` default: the
    paper's device."""
    recording = read_result(folder, law)
    if mech is None:
        mech = Mechanism.default()
    return recording_view(recording, mech, fps=fps, max_frames=max_frames, play=play)


def loop_view(loop, mech=None, time=None, environment=None, *, fps: float = 30.0, max_frames: int = 3000,
              play: bool = True) -> ViewPage:
    """A :class:`~haptic_pin.simulation.LoopResult` animated (as :func:`recording_view`).

    Args:
        loop: the law's result.
        mech: the mechanism it ran on (default: the paper's device; checked by its joints).
        time: the samples' times [s], shape (N,) (``SimulationResult.time``; default: 1 kHz).
        environment: the run's environment (``SimulationResult.config.environment``), or None.
    """
    if mech is None:
        mech = Mechanism.default()
    n = len(loop.q)
    time = np.arange(n) / 1000.0 if time is None else np.asarray(time, dtype=float)
    if time.shape != (n,):
        raise ConfigError(f"time must have shape ({n},), got {time.shape}", "time")
    joints = loop.joints or mech.independent_joints
    n_task = loop.f_des.shape[1]
    recording = Recording(
        path="", law=loop.name, laws=(loop.name,), mode="", joints=tuple(joints),
        wrench_axes=tuple(mech.task.wrench_axes) if n_task == mech.task.n else ("?",) * n_task,
        time=time, session_pose=np.zeros((n, loop.f_des.shape[1])), q=loop.q, f_des=loop.f_des,
        f_user=loop.f_user, saturated=loop.saturated, environment=environment, diverged_at=loop.diverged_at,
    )
    return recording_view(recording, mech, fps=fps, max_frames=max_frames, environment=environment, play=play)
