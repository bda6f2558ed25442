"""Exceptions of haptic-pin.

Every error the library raises on bad input or an impossible request is a :class:`HapticError`.
Each subclass also derives from the matching builtin (``ValueError``, ``KeyError``, ...), so
callers that do not know haptic-pin can still catch it, and it carries the data that explain it.
The command-line front end turns any ``HapticError`` into a one-line message and exit code 1.
"""

from __future__ import annotations


class HapticError(Exception):
    """Base class of every haptic-pin error."""


class ModelError(HapticError, ValueError):
    """The mechanism description (URDF or loop-closure file) is unusable.

    Attributes:
        path: the file at fault, or None.
    """

    def __init__(self, message: str, path: str | None = None):
        super().__init__(message)
        self.path = path


class LoopError(ModelError):
    """A loop of the loop-closure file is malformed: an unknown kind, a side that is not a link
    or frame of the URDF, both sides on one body, redundant rows that cannot be dropped.

    Attributes:
        path: the file at fault, or None.
        index: the loop's position in the file (0-based), or None (the loops together).
    """

    def __init__(self, message: str, path: str | None = None, index: int | None = None):
        super().__init__(message, path)
        self.index = index


class MobilityError(ModelError):
    """The declared independent joints do not match the mechanism's mobility: too few, too many,
    or as many but not a valid set (the loops cannot solve the other joints from them).

    Attributes:
        path: the file at fault, or None.
        mobility: nv minus the loops' independent constraint rows.
        declared: the independent joints declared.
        unsolvable: for an invalid set, the passive joints the loops cannot solve (else ()).
        unconstrained: for too few, the motions no loop constrains with the declared joints held:
            one tuple of joint names per motion (e.g. the common spin of two revolute half-joints
            welded by a frame loop), else ().
    """

    def __init__(
        self, message: str, mobility: int, declared: tuple[str, ...], unsolvable=(), path=None, unconstrained=()
    ):
        super().__init__(message, path)
        self.mobility = mobility
        self.declared = tuple(declared)
        self.unsolvable = tuple(unsolvable)
        self.unconstrained = tuple(tuple(group) for group in unconstrained)


class InputError(HapticError, ValueError):
    """An array argument has the wrong shape or non-finite entries.

    Attributes:
        name: the argument's name.
        expected_shape: the shape that was expected.
        shape: the shape received.
    """

    def __init__(self, message: str, name: str = "", expected_shape=None, shape=None):
        super().__init__(message)
        self.name = name
        self.expected_shape = expected_shape
        self.shape = shape


class LoopClosureError(HapticError, ValueError):
    """The closed kinematic loops could not be closed at the requested configuration.

    Raised when the target is out of reach, at a singularity, or when Newton's method does not
    converge.

    Attributes:
        reason: what went wrong, without the numbers.
        residual: norm of the loop-closure residual at the last iterate [m].
        iterations: Newton iterations performed.
    """

    def __init__(self, message: str, residual: float, iterations: int):
        super().__init__(f"{message} (residual {residual:.3g} m after {iterations} iterations)")
        self.reason = message
        self.residual = residual
        self.iterations = iterations


class AssemblyModeError(LoopClosureError):
    """The loops closed, but in the other assembly mode than the one the mechanism keeps (fixed
    by its first closure, see ``passive_seed``): the same joint angles of the independent
    joints, another configuration of the passive ones."""


class ConfigError(HapticError, ValueError):
    """A configuration (parameters, options, files of a run) is invalid.

    Attributes:
        key: the offending parameter name, or None.
    """

    def __init__(self, message: str, key: str | None = None):
        super().__init__(message)
        self.key = key


class WorkspaceError(HapticError, ValueError):
    """A requested pose or motion leaves the mechanism's workspace (joint limits).

    Attributes:
        joints: names of the joints outside their limits.
    """

    def __init__(self, message: str, joints: tuple[str, ...] = ()):
        super().__init__(message)
        self.joints = joints


class FileError(HapticError, ValueError):
    """A file the user gave is unreadable or malformed; the message starts with ``path:line:``.

    Attributes:
        path: the file at fault, or None.
        line: the line number at fault (1-based), or None.
    """

    def __init__(self, message: str, path: str | None = None, line: int | None = None):
        where = "" if path is None else f"{path}{'' if line is None else f':{line}'}: "
        super().__init__(where + message)
        self.path = path
        self.line = line


class SessionError(FileError):
    """A recorded session (user motion file) is unreadable or malformed (see :class:`FileError`)."""


class ResultError(FileError):
    """A folder is not a result folder of ``haptic simulate`` (no ``summary.json`` or
    ``timeseries.npz``, or one that is malformed), or holds a run of another mechanism than the
    one given (see :class:`FileError`: ``path`` is the folder)."""


class OutputError(HapticError, OSError):
    """Results cannot be written where the user asked (read-only, full disk, ...).

    Attributes:
        path: the destination as the user gave it (never a hidden staging path).
    """

    def __init__(self, message: str, path: str | None = None):
        super().__init__(message)
        self.path = path

    def __str__(self) -> str:
        return str(self.args[0]) if self.args else ""


class HapticWarning(UserWarning):
    """A run that will go ahead but whose inputs are suspect (an unstable gain, a rate below
    what the filters need, a session cut short). The command line prints it as one line."""


class DataError(FileError):
    """A recorded data file (a device log for identification) is unreadable or malformed (see
    :class:`FileError`)."""


class IdentificationError(HapticError, ValueError):
    """The data cannot identify the model (an excitation too short, too few harmonics, a joint
    that does not move) or the fit failed.

    Attributes:
        parameters: names of the base parameters the data leave unidentified.
    """

    def __init__(self, message: str, parameters: tuple[str, ...] = ()):
        super().__init__(message)
        self.parameters = tuple(parameters)


class SweepError(HapticError, RuntimeError):
    """A sweep cannot go on: its executor failed for a reason other than a point's own error
    (those are recorded in the results) or a worker's death (retried once, then recorded).

    Attributes:
        point: the point whose task failed, or None.
    """

    def __init__(self, message: str, point: int | None = None):
        super().__init__(message)
        self.point = point


class DeviceError(HapticError, RuntimeError):
    """A device for the real-time loop cannot serve this run: it declares another mechanism, a
    lower rate, fewer measurements than the law needs, or it failed to start.

    Attributes:
        device: the device adapter's name ("simulated", "log", a plugin's), or "".
    """

    def __init__(self, message: str, device: str = ""):
        super().__init__(message)
        self.device = device


def __getattr__(name):
    """:class:`SingularityError` is defined on first use: it is also a NumPy ``LinAlgError``
    (callers catching either keep working), and importing NumPy here would make every import of
    the package, ``haptic --help`` included, pay for it."""
    if name != "SingularityError":
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    from numpy.linalg import LinAlgError

    class SingularityError(HapticError, LinAlgError):
        """A matrix the computation needs is singular at the given configuration (e.g. the task
        Jacobian at a serial singularity: the tool cannot move in every task direction).

        Attributes:
            q: the tree configuration at fault [rad, m], shape (nq,), or None.
            position: the tool point in world [m], shape (3,), or None.
        """

        def __init__(self, message: str, q=None, position=None):
            super().__init__(message)
            self.q = q
            self.position = position

    globals()["SingularityError"] = SingularityError
    return SingularityError
