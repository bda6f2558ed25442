"""The urethra path A -> B -> C of the paper's Fig. 1: a polyline in the x-y plane of world with
its corner at B rounded, and the closest point, tangent and normal a tool point has on it.

Geometry only (no wrench, no session): :mod:`haptic_pin.environment` renders the tissue's wrench
about it (Eq. 8) and :mod:`haptic_pin.session` generates the insertion along it, so both stand
on this module.
"""

from __future__ import annotations

import math
from functools import cached_property

import numpy as np

from .exceptions import ConfigError
from .kernel_types import kernel_struct
from .schema import number, record, vector

__all__ = ["UrethraPath"]

Point2 = vector(2)
"""An (x, y) point [m] (world)."""
Length = number(ge=0, le=10.0)
"""A length [m], 0 to 10 m."""


@record
class UrethraPath:
    """The desired path A -> B -> C in the x-y plane of world [m], its corner at B rounded.

    The corner is a circular arc of ``corner_radius`` tangent to AB and BC, so that the closest
    path point, the tangent and hence F_r are continuous for a tool within that radius of the
    path (a sharp corner makes the closest point jump across the bisector). The defaults lie
    inside the default device's 0.1 m x 0.1 m workspace (centre (0, 0.16) m); the tangent turns
    from -10.1 deg (AB) to -25.4 deg (BC), inside the wrist's +-30 deg, over 5.3 mm of arc.
    """

    a: Point2 = (-0.045, 0.180)
    """Insertion point A (x, y) [m] (world)."""
    b: Point2 = (0.000, 0.172)
    """Intermediate point B (x, y) [m], where the path turns."""
    c: Point2 = (0.040, 0.153)
    """The bladder C (x, y) [m]."""
    corner_radius: Length = 0.02
    """Radius of the arc that rounds the corner at B [m]; 0 for a sharp corner."""

    def __post_init__(self):
        points = np.array([self.a, self.b, self.c], dtype=float)
        lengths = np.linalg.norm(np.diff(points, axis=0), axis=1)
        if np.any(lengths < 1e-6):
            raise ConfigError("points a, b, c must be distinct")
        if self._cut() >= 0.999 * lengths.min():
            raise ConfigError("must be small enough for its arc to fit on both segments", "corner_radius")

    @property
    def points(self) -> np.ndarray:
        """A, B, C [m], shape (3, 2)."""
        return np.array([self.a, self.b, self.c], dtype=float)

    @cached_property
    def angles(self) -> np.ndarray:
        """Tangent angles of AB and BC about world z [rad], shape (2,)."""
        d = np.diff(self.points, axis=0)
        return np.arctan2(d[:, 1], d[:, 0])

    @cached_property
    def _turn(self) -> float:
        """Signed turn of the tangent at B, BC angle - AB angle, in (-pi, pi] [rad]."""
        phi_ab, phi_bc = self.angles
        return float(np.angle(np.exp(1j * (phi_bc - phi_ab))))

    def _cut(self) -> float:
        """Distance from B to the arc's tangent points [m]."""
        return self.corner_radius * abs(np.tan(0.5 * self._turn))

    @cached_property
    def pieces(self) -> tuple[float, float, float]:
        """(start of the arc s1, its end s2, total length) [m]."""
        l_ab, l_bc = np.linalg.norm(np.diff(self.points, axis=0), axis=1)
        cut = self._cut()
        s1 = l_ab - cut
        s2 = s1 + self.corner_radius * abs(self._turn)
        return float(s1), float(s2), float(s2 + l_bc - cut)

    @property
    def length(self) -> float:
        """Arc length of the whole path [m]."""
        return self.pieces[2]

    @property
    def corner_s(self) -> float:
        """Arc length at the middle of the corner (the point nearest B) [m]."""
        s1, s2, _ = self.pieces
        return 0.5 * (s1 + s2)

    def tangent_angle(self, s) -> np.ndarray:
        """Path tangent angle about world z at arc length s [rad] (desired endoscope axis)."""
        s1, s2, _ = self.pieces
        if isinstance(s, float) and s2 > s1:  # the per-tick call
            return float(self.angles[0]) + min(max((s - s1) / (s2 - s1), 0.0), 1.0) * self._turn
        s = np.asarray(s, dtype=float)
        phi_ab = self.angles[0]
        if s2 == s1:
            return np.where(s <= s1, phi_ab, self.angles[1])
        return phi_ab + np.clip((s - s1) / (s2 - s1), 0.0, 1.0) * self._turn

    def normal_at(self, s) -> np.ndarray:
        """Unit normal (tangent turned +90 deg) at arc length s, shape s.shape + (2,)."""
        angle = self.tangent_angle(s)
        return np.stack((-np.sin(angle), np.cos(angle)), axis=-1)

    def point_at(self, s) -> np.ndarray:
        """Path point at arc length s [m] (clipped to [0, length]), shape s.shape + (2,)."""
        s = np.clip(np.asarray(s, dtype=float), 0.0, self.length)
        p = self.points
        s1, s2, _ = self.pieces
        phi_ab, phi_bc = self.angles
        u_ab = np.array([np.cos(phi_ab), np.sin(phi_ab)])
        u_bc = np.array([np.cos(phi_bc), np.sin(phi_bc)])
        start_arc = p[1] - self._cut() * u_ab
        line_ab = p[0] + s[..., None] * u_ab
        line_bc = p[1] + self._cut() * u_bc + (s - s2)[..., None] * u_bc
        if s2 == s1:
            return np.where((s <= s1)[..., None], line_ab, line_bc)
        turn = self._turn
        radius = self.corner_radius * np.sign(turn)
        centre = start_arc + radius * np.array([-np.sin(phi_ab), np.cos(phi_ab)])
        angle = self.tangent_angle(s)
        arc = centre + radius * np.stack((np.sin(angle), -np.cos(angle)), axis=-1)
        return np.where((s <= s1)[..., None], line_ab, np.where((s >= s2)[..., None], line_bc, arc))

    @cached_property
    def _geometry(self) -> tuple:
        """Scalars of the closest-point search, computed once: A, unit vectors, the arc."""
        (ax, ay), (bx, by) = self.a, self.b
        phi_ab, phi_bc = self.angles.tolist()
        s1, s2, total = self.pieces
        cut, turn = self._cut(), self._turn
        ux, uy, wx, wy = math.cos(phi_ab), math.sin(phi_ab), math.cos(phi_bc), math.sin(phi_bc)
        radius = self.corner_radius * math.copysign(1.0, turn)
        cx, cy = bx - cut * ux - radius * uy, by - cut * uy + radius * ux
        return ax, ay, ux, uy, bx + cut * wx, by + cut * wy, wx, wy, cx, cy, radius, phi_ab, turn, s1, s2, total

    def kernel_params(self):
        """The closest-point geometry for the compiled loop (``haptic_pin._kernel.PathParams``,
        src/loop_params.hpp): the two lines' starts and unit directions, the arc's centre, signed
        radius and turn, the arc lengths, the tangent angles."""
        ax, ay, ux, uy, bx, by, wx, wy, cx, cy, radius, phi_ab, turn, s1, s2, total = self._geometry
        return kernel_struct(
            "PathParams", start_x=ax, start_y=ay, first_x=ux, first_y=uy, second_x=bx, second_y=by, second_dx=wx,
            second_dy=wy, centre_x=cx, centre_y=cy, radius=radius, first_angle=phi_ab, turn=turn, arc_start=s1,
            arc_end=s2, length=total, second_angle=float(self.angles[1]),
        )

    def closest(self, point) -> tuple[np.ndarray, float]:
        """Closest path point to ``point`` (x, y) [m] and its arc length s [m]."""
        px, py, s = self._closest_xy(float(point[0]), float(point[1]))
        return np.array([px, py]), s

    def _closest_xy(self, x: float, y: float) -> tuple[float, float, float]:
        """:meth:`closest` in scalar arithmetic (it runs every control tick): (px, py, s)."""
        ax, ay, ux, uy, bx, by, wx, wy, cx, cy, radius, phi_ab, turn, s1, s2, total = self._geometry
        t = min(max((x - ax) * ux + (y - ay) * uy, 0.0), s1)
        best = (ax + t * ux, ay + t * uy, t)
        t = min(max((x - bx) * wx + (y - by) * wy, 0.0), total - s2)
        candidates = [best, (bx + t * wx, by + t * wy, s2 + t)]
        if s2 > s1:
            # the arc point whose tangent angle phi has its radius direction along x - centre
            rx, ry = x - cx, y - cy
            phi = math.atan2(rx, -ry) if turn > 0 else math.atan2(-rx, ry)
            frac = min(max(math.remainder(phi - phi_ab, 2.0 * math.pi) / turn, 0.0), 1.0)
            phi = phi_ab + frac * turn
            candidates.append((cx + radius * math.sin(phi), cy - radius * math.cos(phi), s1 + frac * (s2 - s1)))
        px, py, s = candidates[0]
        for cx_, cy_, s_ in candidates[1:]:
            if (cx_ - x) ** 2 + (cy_ - y) ** 2 < (px - x) ** 2 + (py - y) ** 2:
                px, py, s = cx_, cy_, s_
        return px, py, s

    def closest_along(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`closest` for N points at once (the same candidates, as arrays): the closest
        path points [m], shape (N, 2), and their arc lengths s [m], shape (N,).

        Args:
            points: (x, y) [m], shape (N, 2) (or (N, 3): z is ignored).
        """
        ax, ay, ux, uy, bx, by, wx, wy, cx, cy, radius, phi_ab, turn, s1, s2, total = self._geometry
        x, y = points[:, 0], points[:, 1]
        t = np.clip((x - ax) * ux + (y - ay) * uy, 0.0, s1)
        candidates = [(ax + t * ux, ay + t * uy, t)]
        t = np.clip((x - bx) * wx + (y - by) * wy, 0.0, total - s2)
        candidates.append((bx + t * wx, by + t * wy, s2 + t))
        if s2 > s1:
            rx, ry = x - cx, y - cy
            phi = np.arctan2(rx, -ry) if turn > 0 else np.arctan2(-rx, ry)
            offset = phi - phi_ab
            offset = offset - 2.0 * np.pi * np.round(offset / (2.0 * np.pi))  # math.remainder's range
            frac = np.clip(offset / turn, 0.0, 1.0)
            phi = phi_ab + frac * turn
            candidates.append((cx + radius * np.sin(phi), cy - radius * np.cos(phi), s1 + frac * (s2 - s1)))
        stack = np.array(candidates)  # (candidate, coordinate, N)
        distance = (stack[:, 0] - x) ** 2 + (stack[:, 1] - y) ** 2
        best = np.argmin(distance, axis=0)  # the first of equals, as in the scalar search
        chosen = stack[best, :, np.arange(len(x))]  # (N, 3)
        return chosen[:, :2], chosen[:, 2]
