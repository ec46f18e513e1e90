"""The position-tracking law of Section 3, written once for every vehicle of the class.

Notation (equation numbers are the paper's):

    e      = R'(p - p_d)                         body-frame position error (Step 1)
    k_e    > 0                                   gain of the virtual law v = R' p_d' - k_e M^-1 e (Step 2)
    z1     = v - R' p_d' + k_e M^-1 e            velocity error (6)
    delta  constant in R^n                       the offset z1 is driven to (Assumption 2)
    phi    = z1 - delta                          error driven to zero (Step 3)
    Gamma  = S(M a) - M S(a) + f_v2,  a = R' p_d'                            (4)
    B      = [g1, S(M delta) + Gamma] restricted to the actuated axes       (3)
    h      = f_v1 - M R' p_d'' + k_e z1 - k_e^2 M^-1 e (+ unactuated terms)
             (printed with p_d'; the derivation gives p_d'', paper-notes N1)
    mu     = [u1, w_act]                         virtual control (7)
    alpha  = B^+ (-h - M^-1 e - M^-1 K_phi phi)  desired mu (Step 3); u1 = alpha_1 (8)
    z2     = w_act - alpha_w                     angular-velocity error (Step 4)
    V3     = 1/2 e'e + 1/2 phi' M^2 phi + c/2 z2' J_a z2                     (9)
    u2     = law (10), with its phi-term and K_z2 term divided by the z2 weight c

so that dV3/dt = -k_e e'M^-1 e + e'delta - phi'K_phi phi - z2'K_z2 z2 (11)
holds exactly along the model's trajectories, for every c > 0 (c = 1 is
the paper's V3; paper-notes N6 explains why heavy vehicles want c > 1).

Angular axes outside ``vehicle.actuated`` (AUV roll) remain states: their
column of S(M delta) + Gamma moves into h, as Section 5.2 does, and the
unactuated rate must not be driven by u2 (checked).

alpha-dot is the derivative of alpha along the model's vector field at the
current state and input, by a complex step, exact to round-off; it is never
a difference of past samples (paper-notes N9).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ConfigError, RankError
from ..geometry import omega_hat, skew
from ..linalg import det_small, solve_small
from ..vehicles.base import VehicleModel
from .gains import Gains

#: Complex-step size. The first-order term is all a complex step uses, so any
#: tiny h gives alpha-dot to round-off; 1e-30 keeps h^2 terms below 1e-60.
_H = 1e-30


@dataclass
class LawOutput:
    """Everything one evaluation of the law computes (for logging and tests).

    V3 (9), its predicted derivative (11) and sigma_min(B) are computed on
    first access: the runner needs them only at log times.
    """

    u: np.ndarray
    """The stacked input [u1, u2]."""
    e: np.ndarray
    z1: np.ndarray
    phi: np.ndarray
    z2: np.ndarray
    alpha: np.ndarray
    alpha_dot: np.ndarray
    B: np.ndarray
    law: "AguiarHespanha"

    @property
    def u1(self) -> float:
        return float(self.u[0])

    @property
    def u2(self) -> np.ndarray:
        return self.u[1:]

    @property
    def V3(self) -> float:
        """V3 = 1/2 e'e + 1/2 phi' M^2 phi + c/2 z2' J_a z2, eq. (9) with the z2 weight c."""
        law, Mphi = self.law, self.law.M @ self.phi
        return float(0.5 * (self.e @ self.e + Mphi @ Mphi + law.gains.z2_weight * self.z2 @ law.Ja @ self.z2))

    @property
    def V3_dot(self) -> float:
        """dV3/dt = -k_e e'M^-1 e + e'delta - phi'K_phi phi - z2'K_z2 z2, eq. (11)."""
        g, e, phi, z2 = self.law.gains, self.e, self.phi, self.z2
        return float(-g.ke * e @ self.law.Minv @ e + e @ g.delta - phi @ g.K_phi @ phi - z2 @ g.K_z2 @ z2)

    @property
    def sigma_min_B(self) -> float:
        return float(np.linalg.svd(self.B, compute_uv=False)[-1])


class AguiarHespanha:
    """Controller (8), (10) for a vehicle of the class (1)-(2).

    Parameters
    ----------
    vehicle : VehicleModel
        The controller's nominal model (possibly perturbed from the plant's).
    gains : Gains
        k_e, K_phi, K_z2, delta and the z2 weight.
    rank_tol : float
        B counts as singular when sigma_min(B) <= rank_tol * max(sigma_max(B), 1).

    Raises
    ------
    ConfigError
        If the gains do not fit the vehicle, or u2 would drive an unactuated axis.
    """

    def __init__(self, vehicle: VehicleModel, gains: Gains, rank_tol: float = 1e-9):
        gains.check_dims(vehicle.dim, len(vehicle.actuated))
        self.vehicle, self.gains = vehicle, gains
        n, nw = vehicle.dim, vehicle.nw
        act = list(vehicle.actuated)
        unact = [i for i in range(nw) if i not in act]
        self._act, self._unact = act, unact
        self.M, self.Minv = vehicle.M, np.linalg.inv(vehicle.M)
        self.J, self.Jinv = vehicle.J, np.linalg.inv(vehicle.J)
        self.Ja = vehicle.J[np.ix_(act, act)]
        P = self.Jinv[act] @ vehicle.G2  # d(w_act)/dt per unit u2
        if P.shape[0] != P.shape[1] or abs(np.linalg.det(P)) < 1e-12:
            raise ConfigError("vehicle", "u2 must drive the actuated angular axes one-to-one")
        if unact and np.abs(self.Jinv[unact] @ vehicle.G2).max() > 1e-12:
            raise ConfigError("vehicle", "u2 accelerates an unactuated axis; the law needs J^-1 G2 zero there")
        self._Pinv = np.linalg.inv(P)
        self.rank_tol = rank_tol
        ke = gains.ke
        # Constant pieces, fused once. With z1 = v - a + k_e M^-1 e substituted,
        # -h - M^-1 e - M^-1 K_phi phi = -f_v1 + M R'p_d'' - k_e z1 + (k_e^2 - 1) M^-1 e - M^-1 K_phi phi.
        self._keMinv = ke * self.Minv
        self._Ce = (ke * ke - 1.0) * self.Minv
        self._MKphi = self.Minv @ gains.K_phi
        self._Smd = skew(self.M @ gains.delta)
        # S(M a) - M S(a) vanishes identically when M is a multiple of I.
        self._gamma_kin = not np.allclose(self.M, self.M[0, 0] * np.eye(n), rtol=0, atol=0)
        self._Jainv_c = np.linalg.inv(self.Ja) / gains.z2_weight
        self._B_cols = [0] + [1 + i for i in range(len(act))]

    # --- the pieces of Section 3 ---------------------------------------------------------------

    def _alpha(self, ref, p, R, v, w):
        """e, z1, phi, B, alpha at one state; complex-safe for the complex step."""
        veh, M = self.vehicle, self.M
        Rt = R.T
        e = Rt @ (p - ref[0])
        a = Rt @ ref[1]
        z1 = v - a + self._keMinv @ e
        phi = z1 - self.gains.delta
        Bw = self._Smd + veh.f_v2(v, R)
        if self._gamma_kin:
            Bw = Bw + skew(M @ a) - M @ skew(a)
        rhs = M @ (Rt @ ref[2]) - veh.f_v1(v, R) - self.gains.ke * z1 + self._Ce @ e - self._MKphi @ phi
        if self._unact:
            rhs = rhs - Bw[:, self._unact] @ w[self._unact]
        B = np.empty((M.shape[0], 1 + len(self._act)), dtype=Bw.dtype)
        B[:, 0] = veh.g1
        B[:, 1:] = Bw[:, self._act]
        try:
            if B.shape[0] == B.shape[1]:
                alpha = solve_small(B, rhs)
            else:  # more inputs than dimensions: the minimum-norm alpha of Section 3
                alpha = B.T @ solve_small(B @ B.T, rhs)
        except np.linalg.LinAlgError:
            self._check_rank(B.real)
            raise
        return e, z1, phi, B, alpha

    def _flow(self, R, v, w, u1):
        """The model's (p', R', v', w_unact') at the current state and input u1 (1)-(2).

        u2 is not needed: alpha does not depend on w_act, and u2 does not
        move w_unact (checked in __init__).
        """
        veh = self.vehicle
        wdot_unact = (self.Jinv @ veh.torque_drift(v, w, R))[self._unact] if self._unact else None
        return R @ v, R @ omega_hat(w), veh.v_dot(v, w, R, u1), wdot_unact

    def _check_rank(self, B):
        sv = np.linalg.svd(B, compute_uv=False)
        if sv[-1] <= self.rank_tol * max(sv[0], 1.0):
            raise RankError(
                f"controller.delta = {self.gains.delta.tolist()} makes B of eq. (3) singular "
                f"(sigma_min = {sv[-1]:.3g}); Assumption 2 needs a delta that keeps B full rank"
            )

    # --- public API ----------------------------------------------------------------------------

    def check_assumption2(self, ref, p, R, v, w):
        """Raise RankError unless B (3) has full rank at this state."""
        self._check_rank(self._alpha(ref, p, R, v, w)[3])

    def alpha_dot_along(self, ref, p, R, v, w, u1):
        """d(alpha)/dt along the model's flow with input u1, by a complex step.

        alpha(x + i h x', t + i h) = alpha(x, t) + i h alpha-dot + O(h^2);
        p_d at t + i h is expanded to first order with the reference's own
        derivatives, which is all a complex step uses.
        """
        pdot, Rdot, vdot, wdot_u = self._flow(R, v, w, u1)
        ref_c = ref[:3] + (1j * _H) * ref[1:4]
        if self._unact:
            w = w.astype(complex)
            w[self._unact] += (1j * _H) * wdot_u
        hi = 1j * _H
        alpha_c = self._alpha(ref_c, p + hi * pdot, R + hi * Rdot, v + hi * vdot, w)[4]
        return alpha_c.imag * (1.0 / _H)

    def __call__(self, ref, p, R, v, w) -> LawOutput:
        """Evaluate u1 (8) and u2 (10) at one state.

        Parameters
        ----------
        ref : ndarray (4, n)
            p_d and its first three derivatives at the current time.
        p, R, v, w : ndarray
            Position (n), rotation (n x n), body velocity (n) and angular velocity (n_w).

        Raises
        ------
        RankError
            If B is singular here (Assumption 2 fails for this delta).
        """
        g = self.gains
        e, z1, phi, B, alpha = self._alpha(ref, p, R, v, w)
        if B.shape[0] == B.shape[1] and abs(det_small(B)) <= self.rank_tol * max(np.abs(B).max(), 1.0) ** B.shape[0]:
            self._check_rank(B)
        u1 = alpha[0]
        alpha_dot = self.alpha_dot_along(ref, p, R, v, w, u1)

        act = self._act
        z2 = w[act] - alpha[1:]
        # (10) for the actuated rows: c J_a z2' = -(Bb' M phi + K_z2 z2).
        wdot_act = alpha_dot[1:] - self._Jainv_c @ (B[:, 1:].T @ (self.M @ phi) + g.K_z2 @ z2)
        u = np.empty(1 + len(act))
        u[0] = u1
        u[1:] = self._Pinv @ (wdot_act - (self.Jinv @ self.vehicle.torque_drift(v, w, R))[act])
        return LawOutput(u, e, z1, phi, z2, alpha, alpha_dot, B, self)
