"""haptic-pin: design and verify force-control laws of closed-chain haptic mechanisms on Pinocchio.

The pipeline runs one way: model (URDF + loop-closure file) -> kinematics (loop closure,
constraint Jacobians, task Jacobian) -> dynamics (M_m, V_m, G_m) -> control -> simulation.
:mod:`haptic_pin.stability` (the paper's 1-dof readings and the analysis of the loop that runs),
:mod:`haptic_pin.identification` and :mod:`haptic_pin.sweep` stand beside it.

The flat API (``haptic_pin.simulate``, ``predict``, ``tune``, ``identify``, ``run_sweep``,
``Mechanism``, ...) is loaded on first use, so that ``import haptic_pin`` stays cheap.
"""

import os
from importlib import import_module

from .exceptions import (
    AssemblyModeError,
    ConfigError,
    DataError,
    DeviceError,
    HapticError,
    IdentificationError,
    InputError,
    LoopClosureError,
    LoopError,
    MobilityError,
    ModelError,
    ResultError,
    SessionError,
    SweepError,
    WorkspaceError,
)

# The toolkit's matrices are small (at most a few dozen rows): a multithreaded BLAS only spins on
# them, and on a loaded machine it is ruinous (`haptic stability`'s 1-dof readings, 35 small
# matrix exponentials: 2.3 s with one BLAS thread, 22.8 s with OpenBLAS's default, load 12 on
# 2 cores). One thread unless the user chose otherwise; it takes effect if NumPy is not yet
# imported (the command line, and any script that imports haptic_pin first).
for _variable in ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_variable, "1")

_LAZY = {
    "ChainState": "kinematics",
    "ChainStates": "kinematics",
    "euler_zyx": "rotations",
    "rotation_zyx": "rotations",
    "Mechanism": "mechanism",
    "N_TASK": "taskspace",
    "TASK_AXES": "taskspace",
    "Actuator": "sidecar",
    "MechanismSpec": "sidecar",
    "load_spec": "sidecar",
    "FULL_SCALE": "taskspace",
    "WRENCH_AXES": "taskspace",
    "UrethraPath": "path",
    "TaskSpace": "taskspace",
    "VirtualEnvironment": "environment",
    "Session": "session",
    "generate_session": "session",
    "load_session_csv": "session",
    "simulate": "simulation",
    "SimulationConfig": "config",
    "load_config": "config",
    "predict": "stability.prediction",
    "zwidth": "stability.zwidth",
    "tune": "tuning",
    "identify": "identification.pipeline",
    "run_sweep": "sweep",
    "load_sweep": "sweep",
    "run_realtime": "realtime",
}

__all__ = [
    "AssemblyModeError",
    "ConfigError",
    "DataError",
    "DeviceError",
    "HapticError",
    "IdentificationError",
    "InputError",
    "LoopClosureError",
    "LoopError",
    "MobilityError",
    "ModelError",
    "ResultError",
    "SessionError",
    "SweepError",
    "WorkspaceError",
    *_LAZY,
]

__version__ = "0.1.0"


def __dir__():
    """The module's names, the lazily imported ones included (for tab completion and dir())."""
    return sorted(set(globals()) | set(__all__))


def __getattr__(name):
    if name in _LAZY:
        return getattr(import_module(f".{_LAZY[name]}", __name__), name)
    raise AttributeError(f"module 'haptic_pin' has no attribute {name!r}")
