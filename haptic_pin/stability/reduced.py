"""A 1-dof reduction of the loop that runs: the simulated law along one task axis.

For insight beside the five-dof prediction (:mod:`.predictive`): the device seen along one
direction e of the tool's plane at a pose (mass M_a = e^T M_m e, the task-space inertia of Eq. 3
along e with the other directions held, as the hand and the law hold them; viscous friction
B_a = e^T J^-T D J^-1 e), the hand's mass, spring
and damper, and the law of :mod:`haptic_pin.control` along e, with its instruments:

    (M_a + m_h) xddot = g F_act(t) - (B_a + b_h) xdot - k_h x,      F_T = m_h xddot + b_h xdot + k_h x,
    F_act = M_hat a_est + F_in  (held over the period, after ``delay`` periods),
    F_in  = F_des + K_p e + I + K_d (e - e_prev) / T,  I += K_i T e,  e = F_des - F_s,
    F_des = -k x - b v_est,   F_s = alpha_s F_s + (1 - alpha_s) F_T(t_k)  (first-order sensor),

with v_est, a_est the encoders' filtered backward differences (or the true v and a for exact
encoders), M_hat the controller's model of M_a, g the drives' true-over-modelled gain; x is
measured from the equilibrium (gravity and its model error move only the equilibrium).

Two readings: *sampled* (exactly the simulator's tick and a zero-order hold of the plant: the
map x[k+1] = A(k) x[k], built column by column from its linear step) and *continuous* (the
filters, the PI and the plant in continuous time, K_d and the delay left out) whose
characteristic polynomial p0(s) + k p1(s) keeps the Routh array and the root locus.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm

from ..exceptions import ConfigError
from ..filters import low_pass_pole
from ..mechanism import Mechanism
from ..simulation.coupled import coupled_hand
from ..simulation.device import Drives
from .ksearch import AffineFamily, first_unstable
from .operating import operating_point
from .routh import hurwitz_stable

__all__ = ["ReducedLoop", "reduced_loop"]


@dataclass(frozen=True)
class ReducedLoop:
    """The 1-dof loop's parameters (SI): masses [kg], dampings [N s/m], stiffness [N/m], gains
    (K_p [-], K_i [1/s], K_d [s]), filter poles alpha = exp(-2 pi f_c T) [-] (None: exact
    estimates), period T [s], delay [samples]."""

    M_a: float
    M_hat: float
    B_a: float
    m_h: float
    k_h: float
    b_h: float
    gain: float
    kp: float
    ki: float
    kd: float
    alpha_v: float | None
    alpha_a: float | None
    alpha_s: float
    period: float
    delay: int = 0
    feed_forward: bool = True
    axis: tuple = (0.0, 1.0)

    # ------------------------------------------------------------------ sampled
    def _layout(self) -> list[str]:
        names = ["x", "xdot", "a_prev"]
        if self.alpha_v is not None:
            names += ["x_prev", "v_est", "a_est"]
        names += ["reading"]
        if self.ki:
            names.append("integral")
        if self.kd:
            names.append("e_prev")
        names += [f"u{i}" for i in range(self.delay)]
        return names

    def _plant(self):
        mt = self.M_a + self.m_h
        a = np.array([[0.0, 1.0, 0.0], [-self.k_h / mt, -(self.B_a + self.b_h) / mt, self.gain / mt], [0, 0, 0]])
        e = expm(a * self.period)
        return e[:2, :2], e[:2, 2], mt

    def step(self, xi: np.ndarray, k: float, b: float) -> np.ndarray:
        """One period of the sampled loop (linear in xi): the next state."""
        names = self._layout()
        s = dict(zip(names, xi))
        T = self.period
        if self.alpha_v is None:
            v_est, a_est = s["xdot"], s["a_prev"]
            out = {}
        else:
            v_est = self.alpha_v * s["v_est"] + (1 - self.alpha_v) * (s["x"] - s["x_prev"]) / T
            a_est = self.alpha_a * s["a_est"] + (1 - self.alpha_a) * (v_est - s["v_est"]) / T
            out = {"x_prev": s["x"], "v_est": v_est, "a_est": a_est}
        f_des = -k * s["x"] - b * v_est
        error = f_des - s["reading"]
        integral = s.get("integral", 0.0) + self.ki * T * error
        f_in = f_des + self.kp * error + integral
        if self.kd:
            f_in += self.kd * (error - s["e_prev"]) / T
            out["e_prev"] = error
        if self.ki:
            out["integral"] = integral
        u = (self.M_hat * a_est if self.feed_forward else 0.0) + f_in
        if self.delay:
            applied = s[f"u{self.delay - 1}"]
            for i in range(self.delay - 1, 0, -1):
                out[f"u{i}"] = s[f"u{i - 1}"]
            out["u0"] = u
        else:
            applied = u
        phi, gamma, mt = self._plant()
        x, xdot = phi @ np.array([s["x"], s["xdot"]]) + gamma * applied
        accel = (self.gain * applied - (self.B_a + self.b_h) * xdot - self.k_h * x) / mt
        f_t = self.m_h * accel + self.b_h * xdot + self.k_h * x
        out.update(x=x, xdot=xdot, a_prev=accel, reading=self.alpha_s * s["reading"] + (1 - self.alpha_s) * f_t)
        return np.array([out[name] for name in names])

    def sampled_matrix(self, k: float, b: float = 0.0) -> np.ndarray:
        """A(k, b) of the sampled loop, shape (n, n) (columns: the step of unit states)."""
        n = len(self._layout())
        return np.column_stack([self.step(np.eye(n)[i], k, b) for i in range(n)])

    def radius(self, ks, b: float = 0.0) -> np.ndarray:
        """Spectral radius of A(k, b) for every k (A is affine in k), shape like ``ks``."""
        a0 = self.sampled_matrix(0.0, b)
        return AffineFamily(a0, self.sampled_matrix(1.0, b) - a0).radius(ks)

    def k_max_sampled(self, b: float = 0.0, k_hi: float = 1e5) -> float | None:
        """The first k [N/m] at which the sampled loop is unstable (0: at k = 0; None: stable to
        k_hi): over 0 and 500 k geometric from 1 N/m to k_hi, then the root to 1e-10 relative."""
        return first_unstable(lambda k: self.radius(k, b), np.concatenate(([0.0], np.geomspace(1.0, k_hi, 500))))

    # ------------------------------------------------------------------ continuous
    def continuous_matrices(self, b: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """(A0, A1): the continuous loop's state matrix is A0 + k A1 (K_d and delay left out);
        states [x, xdot, v_est, a_est, F_s, I] (the estimator states only with filters)."""
        return self._continuous(0.0, b), self._continuous(1.0, b) - self._continuous(0.0, b)

    def _continuous(self, k: float, b: float) -> np.ndarray:
        filt = self.alpha_v is not None
        T = self.period
        wv = -np.log(self.alpha_v) / T if filt else None
        wa = -np.log(self.alpha_a) / T if filt else None
        ws = -np.log(self.alpha_s) / T if self.alpha_s > 0 else None
        names = ["x", "xdot"] + (["v", "a"] if filt else []) + (["fs"] if ws else []) + (["i"] if self.ki else [])
        n = len(names)
        idx = {name: i for i, name in enumerate(names)}
        mt = self.M_a + self.m_h
        ff = self.M_hat if self.feed_forward else 0.0
        # every signal as a row vector over the states (F_T may need xddot: solved below)
        def unit(name):
            row = np.zeros(n)
            row[idx[name]] = 1.0
            return row

        x, xd = unit("x"), unit("xdot")
        v_est = unit("v") if filt else xd
        f_des = -k * x - b * v_est
        # xddot = (g (ff a_est + F_in) - (B + b_h) xdot - k_h x) / mt, F_in = (1 + kp) F_des - kp F_s + I
        fs_row = None if ws is None else unit("fs")
        i_row = unit("i") if self.ki else np.zeros(n)
        base = (1 + self.kp) * f_des + i_row
        if filt:
            # a_est is a state: no algebraic loop
            lead, rest = 1.0, self.gain * (ff * unit("a") + base) - (self.B_a + self.b_h) * xd - self.k_h * x
        else:  # a_est = xddot: (mt - g ff) xddot = g F_in - ...
            lead, rest = 1.0 - self.gain * ff / mt, self.gain * base - (self.B_a + self.b_h) * xd - self.k_h * x
        if fs_row is not None:
            rest = rest - self.gain * self.kp * fs_row
            f_s_signal = fs_row
        else:  # ideal sensor: F_s = F_T = m_h xddot + b_h xdot + k_h x, itself through xddot
            f_t_static = self.b_h * xd + self.k_h * x
            lead = lead + self.gain * self.kp * self.m_h / mt
            rest = rest - self.gain * self.kp * f_t_static
            f_s_signal = None
        if lead == 0:
            raise ConfigError("the feed-forward cancels the whole inertia: the continuous loop is not proper")
        xdd = rest / (mt * lead)
        f_t = self.m_h * xdd + self.b_h * xd + self.k_h * x
        if f_s_signal is None:
            f_s_signal = f_t
        A = np.zeros((n, n))
        A[idx["x"]] = xd
        A[idx["xdot"]] = xdd
        if filt:
            A[idx["v"]] = wv * (xd - unit("v"))
            A[idx["a"]] = wa * (A[idx["v"]] - unit("a"))
        if ws is not None:
            A[idx["fs"]] = ws * (f_t - unit("fs"))
        if self.ki:
            A[idx["i"]] = self.ki * (f_des - f_s_signal)
        return A

    def characteristic_polynomial(self, b: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """(p0, p1), highest power first: det(sI - A0 - k A1) = p0(s) + k p1(s) (k enters
        through one signal, so the determinant is affine in it)."""
        a0, a1 = self.continuous_matrices(b)
        p0 = np.poly(a0)
        p1 = np.poly(a0 + a1) - p0
        return p0, p1

    def continuous_stable(self, ks, b: float = 0.0) -> np.ndarray:
        """Whether the continuous loop is stable at each k, shape like ``ks``: the Hurwitz test
        of p0 + k p1 (:meth:`characteristic_polynomial`, :func:`.routh.hurwitz_stable`)."""
        ks = np.asarray(ks, dtype=float)
        p0, p1 = self.characteristic_polynomial(b)
        return hurwitz_stable(p0 + ks.ravel()[:, None] * p1).reshape(ks.shape)


def reduced_loop(config, mech=None, pose=None, axis=None) -> ReducedLoop:
    """The 1-dof reduction of a :class:`~haptic_pin.simulation.SimulationConfig` at a pose.

    Args:
        config: the simulation config (control "open" drops the force loop: K_p = K_i = 0).
        mech: the controller's model (default: the paper's device).
        pose: task pose (5,) or None (as :func:`.predictive.operating_point`).
        axis: unit direction in the world x-y plane, shape (2,); default the path's normal at
            the pose (where the tissue's stiffness acts).
    """
    mech = mech or Mechanism.from_config(config)
    point = operating_point(config, mech, pose)
    task = mech.task
    if task.is_paper:
        path = config.environment.path
        if axis is None:
            _, s = path.closest(point.pose[:2])
            axis = path.normal_at(s)
        e = np.zeros(5)
        e[:2] = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    else:  # the environment's normal at the tool point, on the task's translation rows
        env = config.environment.for_task(task)
        normal = env.contact_normal(mech.tool_pose(point.q_ind)[0]) if axis is None else np.asarray(axis, float)
        e = np.zeros(task.n)
        e[task.translation] = task.translation_axes @ normal
        e /= np.linalg.norm(e)
    true = mech.with_mass_scale(config.device.mass_scale)
    zero = np.zeros(mech.n_ind)

    def apparent_mass(m):  # e^T M_m e: the task-space inertia along e, the other directions held
        st = m.state(point.q_ind, zero)
        jac_inv = np.linalg.inv(st.jacobian)
        return float(e @ jac_inv.T @ m.mass_matrix(point.q_ind) @ jac_inv @ e), st.jacobian

    M_a, jac = apparent_mass(true)
    M_hat, _ = apparent_mass(mech)
    drives = Drives(mech.actuators, config.device)
    jac_inv = np.linalg.inv(jac)
    B_a = float(e @ jac_inv.T @ np.diag(drives.viscous) @ jac_inv @ e)
    gain = float(np.mean(drives._demand_gain))
    hand = coupled_hand(config, task)  # everything beyond the sensor: the device's handle and the hand
    row = int(task.translation[int(np.argmax(np.abs(e[task.translation])))])  # (the hand is isotropic there)
    T = 1.0 / config.rate
    exact = all(c == 0 for c in config.encoder.counts_per_rev)
    closed = config.control != "open"
    g = config.controller
    return ReducedLoop(
        M_a=float(M_a), M_hat=float(M_hat), B_a=B_a,
        m_h=float(hand.mass[row]), k_h=float(hand.stiffness[row]), b_h=float(hand.damping[row]), gain=gain,
        kp=g.kp if closed else 0.0, ki=g.ki if closed else 0.0, kd=g.kd if closed else 0.0,
        alpha_v=None if exact else low_pass_pole(config.encoder.velocity_cutoff, T),
        alpha_a=None if exact else low_pass_pole(config.encoder.acceleration_cutoff, T),
        alpha_s=low_pass_pole(config.sensor.bandwidth, T),
        period=T, delay=int(getattr(config.device, "delay", 0)), axis=tuple(e[:2] if task.is_paper else e),
        feed_forward=g.inertia == "full",
    )
