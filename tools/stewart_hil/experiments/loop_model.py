"""Linear models of the control loop used to check the SIL and to derive test bounds
(docs/control.md): the per-leg discrete-time loop with the one-period delay, the observer and
the prediction; step-response metrics; l1 norms of impulse responses."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Loop:
    """One leg of the CTC loop with an exact model: gains [1/s^2, 1/s], period [s], observer
    error poles at exp(-omega_o T)."""

    kp: float
    kd: float
    period_s: float
    observer_omega_rad_s: float

    def observer_gains(self) -> tuple[float, float]:
        p = math.exp(-self.observer_omega_rad_s * self.period_s)
        return 1.0 - p * p, (1.0 - p) ** 2 / self.period_s

    def disturbance_response(self, n: int) -> np.ndarray:
        """Leg error e_k [m] for a unit joint-space acceleration disturbance d = 1 m/s^2 acting
        from k = 0; the state of the loop:
          true:      x_{k+1} = Phi x_k + Gamma (u_{k-1} + d)          (u_{k-1}: force in flight)
          observer:  xh_k = xb_k + K (e_k - xb_k[0]),  xb_{k+1} = Phi xh_k + Gamma u_{k-1}
          law:       u_k = -(K_P (xb_{k+1}[0] + T/2 xb_{k+1}[1]) + K_D xb_{k+1}[1]) / s
                     s = 1 + K_P T^2/8 + K_D T/2  (acts over [k+1, k+2]; the errors at the middle
                     of that period under u_k itself, ctc.cpp)
        """
        T = self.period_s
        Phi = np.array([[1.0, T], [0.0, 1.0]])
        Gam = np.array([0.5 * T * T, T])
        k1, k2 = self.observer_gains()
        x = np.zeros(2)
        xb = np.zeros(2)
        u_prev = 0.0
        out = np.empty(n)
        for k in range(n):
            out[k] = x[0]
            xh = xb + np.array([k1, k2]) * (x[0] - xb[0])
            xb_next = Phi @ xh + Gam * u_prev
            s = 1.0 + self.kp * T * T / 8.0 + self.kd * T / 2.0
            u = -(self.kp * (xb_next[0] + 0.5 * T * xb_next[1]) + self.kd * xb_next[1]) / s
            x = Phi @ x + Gam * (u_prev + 1.0)
            xb, u_prev = xb_next, u
        return out


def step_metrics(t: np.ndarray, y: np.ndarray, t0: float, band: float = 0.02) -> dict:
    """Overshoot (fraction of the final value) and settling time [s] into +-band of it, of a
    response y(t) that starts at t0 from 0; the final value is the mean of the last 10 %."""
    m = t >= t0
    tt, yy = t[m] - t0, y[m]
    final = float(np.mean(yy[-max(1, len(yy) // 10) :]))
    overshoot = (
        max(0.0, float(np.max(yy) / final - 1.0))
        if final > 0
        else max(0.0, float(np.min(yy) / final - 1.0))
    )
    outside = np.nonzero(np.abs(yy - final) > band * abs(final))[0]
    settling = float(tt[outside[-1] + 1]) if len(outside) and outside[-1] + 1 < len(tt) else 0.0
    return {"final": final, "overshoot": overshoot, "settling_s": settling}


def l1_second_order(kp: float, kd: float, t_end_s: float = 5.0, n: int = 200001) -> float:
    """Integral of |g(t)| for G(s) = 1 / (s^2 + K_D s + K_P), numerically (exact to 1e-6)."""
    t = np.linspace(0.0, t_end_s, n)
    wn = math.sqrt(kp)
    z = kd / (2 * wn)
    if z < 1 - 1e-9:
        wd = wn * math.sqrt(1 - z * z)
        g = np.exp(-z * wn * t) * np.sin(wd * t) / wd
    elif z > 1 + 1e-9:
        r1, r2 = -z * wn + wn * math.sqrt(z * z - 1), -z * wn - wn * math.sqrt(z * z - 1)
        g = (np.exp(r1 * t) - np.exp(r2 * t)) / (r1 - r2)
    else:
        g = t * np.exp(-wn * t)
    return float(np.trapezoid(np.abs(g), t))


def homogeneous_response(kp: float, kd: float, t: np.ndarray) -> np.ndarray:
    """e(t)/e(0) of e'' + K_D e' + K_P e = 0 with e'(0) = 0."""
    wn = math.sqrt(kp)
    z = kd / (2 * wn)
    if z < 1 - 1e-9:
        wd = wn * math.sqrt(1 - z * z)
        return np.exp(-z * wn * t) * (np.cos(wd * t) + z * wn / wd * np.sin(wd * t))
    if z > 1 + 1e-9:
        s = math.sqrt(z * z - 1)
        r1, r2 = -z * wn + wn * s, -z * wn - wn * s
        return (r2 * np.exp(r1 * t) - r1 * np.exp(r2 * t)) / (r2 - r1)
    return (1 + wn * t) * np.exp(-wn * t)


def l1_disturbance_gain(loop: Loop, n: int = 5000) -> float:
    """Sum of |h_k|, h the loop's response e_k to a one-period unit acceleration pulse (the
    difference of the step response): |e_k| <= this x max|d| for any disturbance d [m/s^2]."""
    g = loop.disturbance_response(n)
    h = np.diff(np.concatenate([[0.0], g]))
    return float(np.sum(np.abs(h)))
