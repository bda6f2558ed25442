"""haptic-pin: design and verify force-control laws of closed-chain haptic mechanisms on Pinocchio.

The pipeline runs one way: model (URDF + loop-closure file) -> kinematics (loop closure,
constraint Jacobians, task Jacobian) -> dynamics (M_m, V_m, G_m) -> control -> simulation.
:mod:`haptic_pin.stability` (1-dof force-loop stability) stands beside it, without Pinocchio.
"""

from .exceptions import ConfigError, HapticError, InputError, LoopClosureError, ModelError, WorkspaceError
from .kinematics import ChainState, euler_zyx, rotation_zyx
from .mechanism import N_TASK, TASK_AXES, Mechanism
from .model import Actuator, MechanismSpec, load_spec

__all__ = [
    "N_TASK",
    "TASK_AXES",
    "Actuator",
    "ChainState",
    "ConfigError",
    "HapticError",
    "InputError",
    "LoopClosureError",
    "Mechanism",
    "MechanismSpec",
    "ModelError",
    "euler_zyx",
    "load_spec",
    "rotation_zyx",
    "WorkspaceError",
]

__version__ = "0.1.0"
