"""What the compiled loop (:mod:`.kernel_loop`) covers: :func:`unsupported` and
:func:`unsupported_plant` name why a :class:`~haptic_pin.simulation.coupled.CoupledLoop` cannot
run compiled (then the Python loop runs), or return None when it can. The list of what is covered
is :mod:`.kernel_loop`'s docstring; tests/test_field_coverage.py checks that every configuration
field is either followed by the compiled loop or refused here.
"""

from __future__ import annotations

import sys

import numpy as np

from .._kernel_chain import KernelChain
from ..control import ClosedLoopController, OpenLoopController
from ..environment import VirtualEnvironment, VirtualSphere, VirtualWall
from ..kernel_types import available
from ..observer import KalmanAcceleration
from ..passivity import PassivityLayer
from .coupled import CoupledLoop, Hand
from .device import Drives, ForceSensor, JointEstimator

__all__ = ["unsupported", "unsupported_law", "unsupported_plant"]

ENVIRONMENTS = (VirtualEnvironment, VirtualWall, VirtualSphere)
"""The law's environments the kernel renders (src/loop_params.hpp ``EnvironmentKind``)."""


def unsupported(loop: CoupledLoop, environment) -> str | None:
    """Why ``loop`` (with this virtual environment) cannot run compiled, or None when it can."""
    controller = loop.controller
    reason = unsupported_law(controller)
    if reason is not None:
        return reason
    if not isinstance(loop.true_mech.chain, KernelChain):
        return "the Python backend"
    if controller.gains.inertia not in ("full", "none", "observer"):
        return f'inertia "{controller.gains.inertia}"'
    observer = controller.observer
    if observer is not None and (type(observer) is not KalmanAcceleration or observer.gain.shape != (loop.n, 3)):
        return f"the observer {type(observer).__name__}"
    compensation = controller.torque_compensation
    if compensation is not None and not _drive_compensation(compensation):
        return f"a torque compensation of another kind than DriveCompensation ({type(compensation).__name__})"
    if type(environment) not in ENVIRONMENTS or not _same_environment(environment, controller.environment):
        return "an environment other than the law's VirtualEnvironment, VirtualWall or VirtualSphere"
    reason = unsupported_plant(loop)
    if reason is not None:
        return reason
    if loop.estimator.phase.any():  # (the plant alone runs compiled with it: its encoders tick in Python)
        return "an encoder phase"
    if type(environment) is VirtualEnvironment and not controller.mech.task.is_paper:
        return "the urethra environment on task rows other than the paper's"
    return None


def unsupported_plant(loop: CoupledLoop) -> str | None:
    """Why the physics of ``loop`` (device, drives, encoders, sensor, hand: all but the law)
    cannot run compiled, or None when it can."""
    if not available():
        return "the compiled kernel is not available"
    if not isinstance(loop.true_mech.chain, KernelChain) or not isinstance(loop.controller.mech.chain, KernelChain):
        return "the Python backend"
    for obj, cls in ((loop.drives, Drives), (loop.estimator, JointEstimator), (loop.sensor, ForceSensor),
                     (loop.hand, Hand)):
        if type(obj) is not cls:
            return f"the instrument {type(obj).__name__}"
    task = loop.controller.mech.task
    for other in (loop.true_mech.task, loop.hand.task):
        if other.axes != task.axes or not np.array_equal(other.selection, task.selection):
            return "the law's model, the device and the hand on different task rows"
    if loop.friction_position_share != 0.5:  # (src/loop.cpp: q += dt / 2 dv)
        return "a friction position share other than 1/2"
    return _python_only_effect(loop.drives, loop.sensor)


def unsupported_law(controller) -> str | None:
    """Why the law's force loop cannot run compiled (None: it can)."""
    if not available():
        return "the compiled kernel is not available"
    if not isinstance(controller.mech.chain, KernelChain):
        return "the Python backend"
    if type(controller) not in (OpenLoopController, ClosedLoopController):
        return f"the law {type(controller).__name__}"
    layer = controller.passivity
    if layer is not None and type(layer) is not PassivityLayer:
        return f"the passivity layer {type(layer).__name__}"
    if layer is not None and layer.task.n != controller.mech.task.n:
        return "a passivity layer on other task rows than the law's"
    return None


def _python_only_effect(drives, sensor) -> str | None:
    """The device effect the kernel does not model (run by the Python loop), named by its
    config field, or None."""
    if getattr(drives, "has_stribeck", False):
        return "device.stribeck_friction (Stribeck friction)"
    if getattr(drives, "has_cogging", False):
        return "device.cogging_torque (cogging)"
    if getattr(drives, "has_compliance", False):
        return "device.joint_stiffness (a compliant drive)"
    if getattr(sensor, "delay", 0):
        return "sensor.delay (a delayed F/T reading)"
    return None


def _same_environment(environment, law_environment) -> bool:
    """Whether ``environment`` is the law's (the same object, or a contact environment with the
    same parameters: the law's is bound to its task by ``for_task``, a copy)."""
    if environment is law_environment:
        return True
    if type(environment) is VirtualEnvironment or type(environment) is not type(law_environment):
        return False
    return environment == law_environment


def _drive_compensation(compensation) -> bool:
    """Whether ``compensation`` is an identified model's DriveCompensation (its module is loaded
    when it is one: no import of the identification from here)."""
    module = sys.modules.get("haptic_pin.identification.model")
    return module is not None and type(compensation) is module.DriveCompensation
