"""Geometry the drawing needs beyond the scene's placements: the camera's target and offset
[m] in WORLD, rotations taking an axis to a direction (3, 3), unit quaternions in three.js's
[x, y, z, w] order, and the triangle mesh of a tube along a polyline [m].
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from .scene import ViewScene

__all__ = ["camera_placement", "quaternions_xyzw", "rotation_from_to", "rotation_y_to", "rotation_z_to", "tube_mesh"]


def camera_placement(scene: ViewScene) -> tuple[np.ndarray, np.ndarray]:
    """Where the camera looks (the centre of everything drawn at the first frame) and its offset
    from there [m] in WORLD: from the front right and above, far enough that the bounding sphere
    fills ~85 % of the 75 deg view."""
    points = [scene.joint_placements[0, :, :3, 3], scene.tool_positions[:1], np.zeros((1, 3))]
    if len(scene.workspace_edges):
        points.append(scene.workspace_edges.reshape(-1, 3))
    shape = scene.environment
    if shape is not None and shape.kind == "path":
        points.append(shape.points)
    points = np.concatenate(points)
    low, high = points.min(axis=0), points.max(axis=0)
    target = 0.5 * (low + high)
    radius = max(0.5 * float(np.linalg.norm(high - low)), 0.05)
    up = scene.up
    front = np.cross(up, [1.0, 0.0, 0.0]) if abs(up[0]) < 0.9 else np.cross(up, [0.0, 1.0, 0.0])
    front /= np.linalg.norm(front)  # (the view's -y for z up: the camera looks from there)
    side = np.cross(front, up)
    direction = -front + 0.45 * side + 0.5 * up
    distance = radius / np.tan(np.radians(0.85 * 37.5))
    return target, distance * direction / np.linalg.norm(direction)


def rotation_y_to(direction) -> np.ndarray:
    """A rotation taking +y (three.js's cylinder axis) to the unit ``direction``, shape (3, 3)."""
    return rotation_from_to(np.array([0.0, 1.0, 0.0]), direction)


def rotation_z_to(direction) -> np.ndarray:
    return rotation_from_to(np.array([0.0, 0.0, 1.0]), direction)


def rotation_from_to(a, b) -> np.ndarray:
    return pin.Quaternion.FromTwoVectors(np.asarray(a, dtype=float), np.asarray(b, dtype=float)).toRotationMatrix()


def quaternions_xyzw(rotations) -> np.ndarray:
    """Unit quaternions [x, y, z, w] (three.js's order) of rotations (K, 3, 3)."""
    return np.array([pin.Quaternion(np.asarray(r)).coeffs() for r in rotations]).reshape(-1, 4)


def tube_mesh(points: np.ndarray, radius: float, sides: int = 8) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (P * sides, 3) and triangles (2 (P - 1) sides, 3) of a tube of ``radius`` along
    a polyline (P, 3) (consecutive duplicate points dropped)."""
    keep = np.concatenate(([True], np.linalg.norm(np.diff(points, axis=0), axis=1) > 1e-12))
    points = points[keep]
    if len(points) < 2:
        return np.empty((0, 3)), np.empty((0, 3), dtype=int)
    tangents = np.gradient(points, axis=0)
    tangents /= np.linalg.norm(tangents, axis=1, keepdims=True)
    reference = np.where(np.abs(tangents[:, 2:3]) < 0.9, [[0.0, 0.0, 1.0]], [[1.0, 0.0, 0.0]])
    u = np.cross(tangents, reference)
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    w = np.cross(tangents, u)
    angles = 2.0 * np.pi * np.arange(sides) / sides
    ring = np.cos(angles)[None, :, None] * u[:, None, :] + np.sin(angles)[None, :, None] * w[:, None, :]
    vertices = (points[:, None, :] + radius * ring).reshape(-1, 3)
    p = np.arange(len(points) - 1)[:, None] * sides
    s = np.arange(sides)[None, :]
    a, b = p + s, p + (s + 1) % sides
    c, d = a + sides, b + sides
    faces = np.concatenate((np.stack((a, b, d), -1).reshape(-1, 3), np.stack((a, d, c), -1).reshape(-1, 3)))
    return vertices, faces
