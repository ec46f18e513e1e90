"""A baseline for spatial vehicles with a surge force and pitch and yaw torques: line-of-sight
guidance over PID surge, pitch and yaw loops.

Guidance follows the lookahead-based LOS of Fossen's handbook (T. I. Fossen, *Handbook of Marine
Craft Hydrodynamics and Motion Control*, Wiley, 2nd ed. 2021, its chapter on guidance systems), in its
3-D form (Breivik and Fossen, "Principles of guidance-based path following in 2D and 3D", IEEE
CDC-ECC 2005; Lekkas and Fossen, "Line-of-sight guidance for path following of marine vehicles",
in O. Gal (ed.), *Advanced in Marine Robotics*, Lambert 2013), with the path-tracking speed law of Breivik and
Fossen ("Guidance laws for planar motion control", IEEE CDC 2008) so that a time-parametrised
p_d(t) is tracked, not only its path. Written z up, x forward, y left, heading psi about z and
pitch theta about body y (nose down positive, the ZYX angles of R):

    path angles   pi_h = atan2(p_d'_y, p_d'_x),   pi_v = atan2(p_d'_z, |p_d'_xy|)
    path frame    (s, e, h) = R_p' (p - p_d)        along-track, cross-track (left), vertical-track (up)
    steering      chi_d   = pi_h - atan(e / Delta_h)                       course
                  gamma_d = pi_v - atan(h / Delta_v)                       flight-path angle
    attitude      psi_d = chi_d - beta,  theta_d = -(gamma_d - alpha_a)    beta = atan2(v_y, v_x),
                                                                           alpha_a = atan2(v_z, v_x)
    speed         u_d = |p_d'| - U_a s / sqrt(s^2 + Delta_s^2)

The sideslip beta and angle of attack alpha_a are measured (the handbook's psi_d = chi_d - beta
with beta known), so that the velocity, not the nose, points along the line of sight.

The loops are the handbook's SISO PID by pole placement (its chapter on motion control; the
``PIDpolePlacement`` in Fossen's Python Vehicle Simulator), on a mass-damper-spring m x'' + d x' +
k x = tau, each for a natural frequency omega_n and relative damping zeta:

    Kp = m omega_n^2 - k,   Kd = 2 zeta omega_n m - d,   Ki = omega_n / 10 Kp
    tau = -Kp x~ - Kd x~' - Ki int x~

with (m, d, k) = (J_zz, -df_w,z/dr, 0) in yaw and (J_yy, -df_w,y/dq, restoring stiffness) in
pitch, read from the vehicle's nominal model at the path speed, level. The x~' feed forward the
path's own turn and climb rates. Surge is the same pole placement one derivative down, on the
position int u~: the speed loop is a PI with the model's drag as feedforward,

    tau_u = m11 u_d' - f_v1(u_d e1, R)_x - Kp_u u~ - Ki_u int u~,    u~ = sign(u) |v| - u_d
    Kp_u = 2 zeta omega_u m11,   Ki_u = m11 omega_u^2

on the speed |v|, which the steering lays along the path, not the surge u, which falls short of
it by the angle of attack (regulating u left a 5 mm along-track offset on a straight line), nor
the speed along the path's tangent, which turns negative while the vehicle turns back toward the
path and then winds the integrator up (it orbited a set-point at 7.3 m, measured). The
hull's own drag slope d_u is not subtracted from Kp_u, as pole placement would: it only damps
the loop more, and on the AUV it exceeds 2 zeta omega_u m11, which would leave no proportional
action at all once the model's drag is wrong (a 4.6 m lag at half the drag, measured). Each
integrator runs (forward Euler, as the handbook's) only while its error is within a band, the
usual conditional-integration anti-windup. Roll is not actuated and is left to the vehicle's
restoring moment.

What its sources claim: on a straight line, with the heading loop exact, the cross-track error
obeys e' = -U e / sqrt(e^2 + Delta^2) and converges exponentially (uniform semiglobal
exponential stability; Fossen and Pettersen, Automatica 50(11), 2014), and the along-track error
likewise under the speed law. For curved paths they claim no exact convergence; on the shipped
helix the error settles at 0.4 mm. LOS claims path following, not Theorem 1's tracking bound,
and needs the path to move: on a set-point the line of sight points at p_d (pure pursuit), the
speed law slows the vehicle as it arrives, and a hull that needs speed for lift then drifts.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import ConfigError
from . import compiled
from .gains import positive
from .protocol import Controller

E1 = np.array([1.0, 0.0, 0.0])
#: Below this path speed (m/s) the path has no direction, and the line of sight points at p_d itself.
STILL = compiled.STILL
#: Below this surge (m/s) the sideslip and angle of attack are taken as zero: they mean nothing at rest.
MOVING = compiled.MOVING


def pid_gains(m: float, d: float, k: float, omega: float, zeta: float) -> tuple[float, float, float]:
    """The handbook's pole placement for m x'' + d x' + k x = tau: (Kp, Kd, Ki)."""
    kp = m * omega ** 2 - k
    return kp, 2.0 * zeta * omega * m - d, omega / 10.0 * kp


#: (R_p, pi_h, pi_v, pi_h', pi_v'): the path-tangential frame at p_d and the path angles' rates. A still
#: reference (set-point) has no tangent: the frame then points from p to p_d, turning the guidance into
#: pure pursuit, with rates zero.
path_frame = compiled.path_frame


class LosPid(Controller):
    """Lookahead LOS guidance with the handbook's PID surge, pitch and yaw loops (see the module's notes).

    Parameters
    ----------
    lookahead, lookahead_vertical : float
        Delta_h and Delta_v of the steering laws (m), > 0.
    approach_speed, along_track_distance : float
        U_a (m/s) and Delta_s (m) of the speed law: how fast, at most, the vehicle closes an
        along-track gap, and over what distance that correction saturates.
    yaw_bandwidth, pitch_bandwidth, surge_bandwidth : float
        omega_n of each loop (rad/s). The pitch loop's must exceed the vehicle's own restoring
        frequency sqrt(k / J_yy), or Kp would be negative (refused at build).
    damping_ratio : float
        zeta of the yaw and pitch loops.
    angle_band, speed_band : float
        The integrators run only while |error| is within these (rad, m/s).
    """

    def __init__(self, lookahead: float = 10.0, lookahead_vertical: float = 10.0, approach_speed: float = 0.5,
                 along_track_distance: float = 5.0, yaw_bandwidth: float = 0.5, pitch_bandwidth: float = 1.5,
                 surge_bandwidth: float = 0.2, damping_ratio: float = 1.0, angle_band: float = 0.2,
                 speed_band: float = 1.0):
        values = dict(lookahead=lookahead, lookahead_vertical=lookahead_vertical, approach_speed=approach_speed,
                      along_track_distance=along_track_distance, yaw_bandwidth=yaw_bandwidth,
                      pitch_bandwidth=pitch_bandwidth, surge_bandwidth=surge_bandwidth,
                      damping_ratio=damping_ratio, angle_band=angle_band, speed_band=speed_band)
        for name, value in values.items():
            setattr(self, name, positive(f"controller.params.{name}", value))
        self.reset()

    def reset(self) -> None:
        self._g = None  # the loops' gains, made at the first call, at that call's path speed
        self._P = self._P_for = None
        self._X = np.array([np.nan, 0.0, 0.0, 0.0])  # the last call's t (NaN: none yet), int u~, theta~, psi~

    def check(self, model) -> None:
        """ConfigError unless u1 is a surge force and u2 the pitch and yaw torques, and the pitch
        loop's gains come out positive on this vehicle."""
        if model.dim != 3 or not np.allclose(model.g1, E1) or model.G2.shape != (3, 2) or \
                not np.allclose(model.G2, np.eye(3)[:, 1:]):
            raise ConfigError("controller.type", "los-pid needs u1 a surge force and u2 the pitch and yaw torques "
                                                 "(g1 = e1, G2 = [e2, e3])")
        self.gains(model, 1.0)

    def gains(self, model, speed: float) -> np.ndarray:
        """Rows (Kp, Kd, Ki) of the surge, pitch and yaw loops, from the nominal model at ``speed``
        forward, level."""
        zero, eye, v0 = np.zeros(3), np.eye(3), speed * E1
        h = 1e-6
        # Linearised: d_q, d_r = -d f_w / dw, k = -d f_w,y / d theta.
        dw = [-(model.f_w(v0, h * eye[i], eye)[i] - model.f_w(v0, -h * eye[i], eye)[i]) / (2 * h) for i in (1, 2)]
        c, s = math.cos(h), math.sin(h)
        pitched = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])  # theta = h, nose down
        k_q = -(model.f_w(v0, zero, pitched)[1] - model.f_w(v0, zero, pitched.T)[1]) / (2 * h)
        J, m11 = np.diag(model.J), float(model.M[0, 0])
        g = np.zeros((3, 3))
        w_u, zeta = self.surge_bandwidth, self.damping_ratio
        g[0] = 2.0 * zeta * w_u * m11, 0.0, m11 * w_u ** 2
        g[1] = pid_gains(J[1], dw[0], k_q, self.pitch_bandwidth, self.damping_ratio)
        g[2] = pid_gains(J[2], dw[1], 0.0, self.yaw_bandwidth, self.damping_ratio)
        if g[1, 0] <= 0:
            raise ConfigError("controller.params.pitch_bandwidth",
                              f"gives Kp = {g[1, 0]:.4g} on this vehicle; expected above "
                              f"{math.sqrt(max(k_q, 0.0) / J[1]):.4g} rad/s, its own restoring frequency sqrt(k / J_yy)")
        g[1:, 1] = np.maximum(g[1:, 1], 0.0)  # the hull's own damping already exceeds what zeta asks
        return g

    def compute(self, t, p, R, v, w, ref, model):
        kind, P, X = self.kernel(model, ref)
        return compiled.for_model(model).step(kind, P, X, t, ref, p, R, v, w)

    def kernel(self, model, ref0):
        """(kind, P, X) for the compiled loop (``mjtrack.control.compiled.los``); the gains are made at the
        first call, at the path speed of its reference ``ref0``, and X is this controller's own state."""
        if self._g is None:
            self._g = self.gains(model, max(float(np.linalg.norm(ref0[1])), 0.1))
            self._P = None
        return compiled.LOS, self.constants(model), self._X

    def constants(self, model) -> np.ndarray:
        """``compiled.los``'s P for ``model``, made once per model."""
        if self._P is None or self._P_for is not model:
            self._P = compiled.pack(model, self._guidance_constants(), self.speed_band, self.angle_band,
                                    model.M[0, 0], self._g)
            self._P_for = model
        return self._P

    def _guidance_constants(self):
        return [self.lookahead, self.lookahead_vertical, self.approach_speed, self.along_track_distance]
