"""Reading a URDF safely: its text (:func:`read_urdf`: size-capped, no entity declared, nothing
external resolved), Pinocchio's tree of it (:func:`parse_urdf`), and a check of its inertial data
(:func:`check_urdf_physics`: masses and inertias a rigid body can have). Used by
:func:`haptic_pin.model.build_model` and :class:`haptic_pin.mechanism.Mechanism`.
"""

from __future__ import annotations

import os
import sys
import tempfile
from pathlib import Path

import numpy as np
import pinocchio as pin

from .exceptions import ModelError
from .reader import read_text

__all__ = ["MAX_URDF_ENTITIES", "check_urdf_physics", "parse_urdf", "read_urdf"]


MAX_URDF_ENTITIES = 0
"""Entity declarations accepted in a URDF: none. urdfdom (the parser Pinocchio uses) expands no
declared entity, so a URDF that declares one cannot be read as its author meant; refusing them
before any parser sees the file also rules out entity-expansion bombs ("billion laughs") and
external entities (local files or URLs) in every parser that reads it after (yourdfpy's lxml,
Python's expat)."""


def _urdf_root(urdf_path: str, text: str):
    """The XML root of a URDF's text, parsed by defusedxml: no DTD entity declared, nothing
    external resolved; a one-line ModelError (line and column, never the contents)."""
    import defusedxml
    import defusedxml.ElementTree as SafeTree

    try:
        return SafeTree.fromstring(text, forbid_dtd=False, forbid_entities=True, forbid_external=True)
    except defusedxml.EntitiesForbidden as exc:
        raise ModelError(
            f"cannot parse URDF {urdf_path}: it declares the XML entity {str(exc.name)[:40]!r}; "
            f"a URDF may declare none (urdfdom expands none; entity bombs and external files are refused)",
            urdf_path,
        ) from None
    except (defusedxml.ExternalReferenceForbidden, defusedxml.NotSupportedError):
        raise ModelError(
            f"cannot parse URDF {urdf_path}: it refers to an external entity or DTD (never resolved)", urdf_path
        ) from None
    except SafeTree.ParseError as exc:
        line, column = getattr(exc, "position", (None, None))
        raise ModelError(
            f"cannot parse URDF {urdf_path}: not well-formed XML (line {line}, column {column})", urdf_path
        ) from None


def read_urdf(urdf_path: str | Path) -> str:
    """A URDF's text, read by :func:`haptic_pin.reader.read_text` (a regular file under the size
    cap) and checked as XML before any other parser sees it: well-formed, no entity declared,
    nothing external (:data:`MAX_URDF_ENTITIES`), a ``<robot>`` root.

    Raises:
        ModelError: one line naming the file (never its contents).
    """
    urdf_path = str(urdf_path)
    text = read_text(urdf_path, "URDF", error=ModelError)
    root = _urdf_root(urdf_path, text)
    if root.tag != "robot":
        raise ModelError(f"cannot parse URDF {urdf_path}: its root element is not <robot>", urdf_path)
    return text


def parse_urdf(urdf_path: str | Path) -> pin.Model:
    """Parse a URDF with Pinocchio, turning urdfdom's console output into the error message.

    Raises:
        ModelError: the file is missing or is not a valid URDF.
    """
    urdf_path = str(urdf_path)
    if not os.path.exists(urdf_path):
        raise ModelError(f"URDF file not found: {urdf_path}", urdf_path)
    text = read_urdf(urdf_path)
    with tempfile.TemporaryFile() as captured:
        sys.stderr.flush()
        saved = os.dup(2)
        os.dup2(captured.fileno(), 2)  # urdfdom prints its errors on the C stderr
        try:
            model = pin.buildModelFromXML(text)  # (the text checked by read_urdf, read once)
            error = None
        except (RuntimeError, ValueError) as exc:
            error = str(exc)
        finally:
            os.dup2(saved, 2)
            os.close(saved)
        captured.seek(0)
        console = captured.read().decode(errors="replace")
    if error is not None:
        detail = " ".join((console.strip() or error.strip() or "parse error").split())
        raise ModelError(f"cannot parse URDF {urdf_path}: {detail[:300]}", urdf_path)
    return model


def check_urdf_physics(urdf_path: str | Path) -> None:
    """Check what Pinocchio's URDF parser lets through: every link's mass finite and >= 0 (a
    mass urdfdom cannot read, such as "nan", is dropped by it and would read as 0 kg), its
    inertia finite, symmetric positive semi-definite and a rigid body's (each principal moment
    at most the sum of the two others), and every moving joint's axis finite and non-zero.

    Raises:
        ModelError: naming the link or joint and the file.
    """
    urdf_path = str(urdf_path)
    root = _urdf_root(urdf_path, read_urdf(urdf_path))

    def number(element, attribute, what):
        text = element.get(attribute, "0")
        try:
            value = float(text)
        except ValueError:
            value = float("nan")
        if not np.isfinite(value):
            raise ModelError(f"{urdf_path}: {what} {attribute}={text!r} is not a finite number", urdf_path)
        return value

    for link in root.iter("link"):
        inertial = link.find("inertial")
        if inertial is None:
            continue
        name = link.get("name", "?")
        mass = inertial.find("mass")
        if mass is not None:
            m = number(mass, "value", f"link '{name}': mass")
            if m < 0:
                raise ModelError(f"{urdf_path}: link '{name}' has a negative mass ({m:g} kg)", urdf_path)
        inertia = inertial.find("inertia")
        if inertia is not None:
            i = {k: number(inertia, k, f"link '{name}': inertia") for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")}
            matrix = np.array(
                [[i["ixx"], i["ixy"], i["ixz"]], [i["ixy"], i["iyy"], i["iyz"]], [i["ixz"], i["iyz"], i["izz"]]]
            )
            moments = np.linalg.eigvalsh(matrix)
            tol = 1e-9 * max(float(np.abs(moments).max()), 1e-300)
            if moments[0] < -tol or moments[2] > moments[0] + moments[1] + tol:
                raise ModelError(
                    f"{urdf_path}: link '{name}' has an inertia that is not a rigid body's (principal moments "
                    f"{', '.join(f'{x:.3g}' for x in moments)} kg m^2: each must be >= 0 and at most the sum of the "
                    "two others)",
                    urdf_path,
                )
    for joint in root.iter("joint"):
        if joint.get("type") not in ("revolute", "continuous", "prismatic"):
            continue
        axis = joint.find("axis")
        if axis is None:
            continue  # (the URDF default, 1 0 0)
        text = axis.get("xyz", "1 0 0")
        try:
            xyz = np.array([float(x) for x in text.split()])
        except ValueError:
            xyz = np.full(3, np.nan)
        if xyz.shape != (3,) or not np.all(np.isfinite(xyz)) or np.linalg.norm(xyz) < 1e-12:
            raise ModelError(
                f"{urdf_path}: joint '{joint.get('name', '?')}' has axis xyz={text!r}: an axis must be three finite "
                "numbers, not all zero",
                urdf_path,
            )
