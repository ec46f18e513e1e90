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
    alpha  = B^+ (-h - (1/b) M^-1 e - M^-1 K_phi phi)   desired mu (Step 3); u1 = alpha_1 (8)
             (B^+ = B'(B B')^-1 when B is wide, as for a quadrotor)
    z2     = w_act - alpha_w                     angular-velocity error (Step 4)
    V3     = 1/2 e'e + b/2 phi' M^2 phi + c/2 z2' J_a z2                     (9)
    u2     = law (10), with its phi-term scaled by b/c, so that
             J_a z2' = -(b/c) B_b' M phi - K_z2 z2 for every b, c (paper-notes N5, N11)

so that dV3/dt = -k_e e'M^-1 e + e'delta - b phi'K_phi phi - c z2'K_z2 z2 (11)
holds exactly along the model's trajectories, for every b, c > 0 (b = c = 1
is the paper's V3; paper-notes N5, N11 and A7 explain why heavy vehicles want
c > 1 and light ones b > 1). With ``h_form = "section5"`` (Section 5's examples)
-D(v) phi stays out of h and -D_w z2 out of u2, as damping; (11) gains
-b phi' M D(v) phi - c z2' D_w z2 (paper-notes H2, A8, A10).

Angular axes outside ``vehicle.actuated`` (AUV roll) remain states: their
column of S(M delta) + Gamma moves into h, as Section 5.2 does, and the
unactuated rate must not be driven by u2 (checked).

alpha-dot is the derivative of alpha along the model's vector field at the
current state and input, by a complex step, exact to round-off; it is never
a difference of past samples (paper-notes N7).

The arithmetic lives in ``kernel.py``, compiled by numba; this module holds
the constants, checks the vehicle and gains, and wraps the results.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ConfigError, RankError
from ..support.geometry import skew
from ..support.linalg import surely_full_rank
from ..support import specialise
from ..vehicles.base import VehicleModel
from . import kernel
from .gains import Gains


@dataclass
class LawOutput:
    """Everything one evaluation of the law computes (for logging and tests).

    The internals are views into one packed vector; V3 (9), its predicted
    derivative (11) and sigma_min(B) are computed on access, since the runner
    needs them only at log times.
    """

    u: np.ndarray
    """The stacked input [u1, u2]."""
    info: np.ndarray
    law: "AguiarHespanha"

    def _part(self, name):
        a, b = self.law._slices[name]
        return self.info[a:b]

    e = property(lambda self: self._part("e"), doc="e = R'(p - p_d)")
    z1 = property(lambda self: self._part("z1"), doc="z1 of (6)")
    phi = property(lambda self: self._part("phi"), doc="phi = z1 - delta")
    z2 = property(lambda self: self._part("z2"), doc="z2 = w_act - alpha_w")
    alpha = property(lambda self: self._part("alpha"), doc="alpha of Step 3")
    alpha_dot = property(lambda self: self._part("alpha_dot"), doc="d(alpha)/dt along the flow")

    @property
    def error(self) -> float:
        """|p - p_d| = |e|."""
        return float(self._part("error")[0])

    @property
    def B(self) -> np.ndarray:
        return self._part("B").reshape(self.law._B_shape)

    @property
    def u1(self) -> float:
        return float(self.u[0])

    @property
    def u2(self) -> np.ndarray:
        return self.u[1:]

    @property
    def V3(self) -> float:
        """V3 = 1/2 e'e + b/2 phi' M^2 phi + c/2 z2' J_a z2, eq. (9) with the weights b and c."""
        return self.law.V3(self.e, self.phi, self.z2)

    @property
    def V3_dot(self) -> float:
        """dV3/dt = -k_e e'M^-1 e + e'delta - b phi'K_phi phi - c z2'K_z2 z2, eq. (11) with the
        weights b and c, less b phi' M D(v) phi + c z2' D_w z2 in Section 5's form (h and u2)."""
        return self.law.V3_dot(self.e, self.phi, self.z2) - self.extra_damping

    @property
    def extra_damping(self) -> float:
        """What Section 5's form adds to -V3' beyond (11): b phi' M D(v) phi + c z2' D_w z2 (0 in Section 3's)."""
        return float(self._part("extra_damping")[0])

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
        self.M, self.Minv = vehicle.M, np.linalg.inv(vehicle.M)
        self.J, self.Jinv = vehicle.J, np.linalg.inv(vehicle.J)
        self.Ja = vehicle.J[np.ix_(act, act)]
        P = self.Jinv[act] @ vehicle.G2  # d(w_act)/dt per unit u2
        if P.shape[0] != P.shape[1] or abs(np.linalg.det(P)) < 1e-12:
            raise ConfigError("vehicle", "u2 must drive the actuated angular axes one-to-one")
        if unact and np.abs(self.Jinv[unact] @ vehicle.G2).max() > 1e-12:
            raise ConfigError("vehicle", "u2 accelerates an unactuated axis; the law needs J^-1 G2 zero there")
        self.rank_tol = rank_tol
        try:  # the law compiled for this vehicle's own forces (mjtrack.support.specialise)
            self.kernel = specialise.for_vehicle(specialise.KERNEL, vehicle)
        except ImportError as exc:
            raise ConfigError("vehicle", f"no compiled law for the vehicle model {vehicle.name!r}: {exc}") from None
        ke = gains.ke
        na = len(act)
        # Constant pieces, fused once. With z1 = v - a + k_e M^-1 e substituted,
        # -h - (1/b) M^-1 e - M^-1 K_phi phi = -f_v1 + M R'p_d'' - k_e z1 + (k_e^2 - 1/b) M^-1 e - M^-1 K_phi phi.
        self._Smd = skew(self.M @ gains.delta)
        self._fields = dict(
            prm=vehicle.prm, M=self.M, Minv=self.Minv, keMinv=ke * self.Minv,
            Ce=(ke * ke - 1.0 / gains.phi_weight) * self.Minv, MKphi=self.Minv @ gains.K_phi, Smd=self._Smd,
            delta=gains.delta, ke=float(ke), g1=vehicle.g1.astype(float),
            act=np.array(act, dtype=np.int64), unact=np.array(unact, dtype=np.int64),
            # S(M a) - M S(a) vanishes identically when M is a multiple of I.
            gamma_kin=not np.array_equal(self.M, self.M[0, 0] * np.eye(n)), split=gains.h_form == "section5",
            J=self.J, Jinv=self.Jinv, Ja=self.Ja, Jainv=np.linalg.inv(self.Ja), b=float(gains.phi_weight),
            c=float(gains.z2_weight), Kz2=gains.K_z2, Pinv=np.linalg.inv(P), rank_tol=rank_tol)
        self._C, self._I = kernel.pack(self._fields)
        self._F = self.kernel.unpack(self._C, self._I)
        self._slices = kernel.info_layout(n, na)  # the kernel's own declaration of info (kernel.INFO)
        self._B_shape = (n, 1 + na)
        self._rank_at = self._slices["rank"][0]

    def reproduce_printed_b_sign(self) -> "AguiarHespanha":
        """Use Section 5's printed sign of delta's term in B, -S(M delta), in place of the derived one.

        The printed sign is an erratum (docs/paper-notes.md, H1); this exists so the regression
        tests can show what it does. Returns self.
        """
        self._fields["Smd"] = -self._Smd
        self._C, self._I = kernel.pack(self._fields)
        self._F = self.kernel.unpack(self._C, self._I)
        return self

    # --- Lyapunov function ---------------------------------------------------------------------

    def V3(self, e, phi, z2):
        """V3 of (9) with the weights b, c; e, phi and z2 may be stacked along a leading axis."""
        Mphi = np.einsum("ij,...j->...i", self.M, phi)
        quad = np.einsum("...i,ij,...j->...", z2, self.Ja, z2)
        out = 0.5 * (np.einsum("...i,...i->...", e, e) + self.gains.phi_weight * np.einsum("...i,...i->...", Mphi, Mphi)
                     + self.gains.z2_weight * quad)
        return float(out) if np.ndim(out) == 0 else out

    def V3_dot(self, e, phi, z2):
        """(11) with the weights b, c: -k_e e'M^-1 e + e'delta - b phi'K_phi phi - c z2'K_z2 z2 (stackable)."""
        g = self.gains
        out = (-g.ke * np.einsum("...i,ij,...j->...", e, self.Minv, e) + np.einsum("...i,i->...", e, g.delta)
               - g.phi_weight * np.einsum("...i,ij,...j->...", phi, g.K_phi, phi)
               - g.z2_weight * np.einsum("...i,ij,...j->...", z2, g.K_z2, z2))
        return float(out) if np.ndim(out) == 0 else out

    @property
    def info_size(self) -> int:
        """Length of the ``info`` vector the kernel returns."""
        return max(b for _, b in self._slices.values())

    def log_terms(self, info: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(V3, V3_dot, sigma_min_B) for a stack of ``info`` rows, as ``LawOutput`` computes each."""
        part = {name: info[:, a:b] for name, (a, b) in self._slices.items()}
        e, phi, z2 = part["e"], part["phi"], part["z2"]
        B = part["B"].reshape((len(info), *self._B_shape))
        ok = np.isfinite(B).all(axis=(1, 2))
        sigma = np.full(len(info), np.nan)
        if ok.any():
            sigma[ok] = np.linalg.svd(B[ok], compute_uv=False)[:, -1]
        return self.V3(e, phi, z2), self.V3_dot(e, phi, z2) - part["extra_damping"][:, 0], sigma

    # --- evaluation ----------------------------------------------------------------------------

    @property
    def packed(self) -> tuple[np.ndarray, np.ndarray]:
        """(C, I): the law's constants as the compiled kernel takes them (``self.kernel.law(C, I, ...)``)."""
        return self._C, self._I

    def slice_of(self, name: str) -> tuple[int, int]:
        """Where the part ``name`` of ``info`` (e, z1, phi, z2, alpha, alpha_dot, B, or an entry of ``kernel.TAIL``)
        sits: (start, stop)."""
        return self._slices[name]

    @property
    def B_shape(self) -> tuple[int, int]:
        """The shape of B (3), n x (1 + n_a), stored row-major in ``info``."""
        return self._B_shape

    def index(self, name: str) -> int:
        """Where the scalar entry ``name`` of ``kernel.TAIL`` (rank, error, health, ...) sits in ``info``."""
        return self._slices[name][0]

    def check_rank(self, B):
        """Raise RankError unless sigma_min(B) > rank_tol * max(sigma_max(B), 1) (Assumption 2)."""
        sv = np.linalg.svd(B, compute_uv=False) if np.isfinite(B).all() else np.array([np.nan])
        if not np.isfinite(sv).all() or sv[-1] <= self.rank_tol * max(sv[0], 1.0):
            raise RankError(
                f"B of eq. (3) is singular here (sigma_min = {sv[-1]:.3g}): Assumption 2 fails for "
                f"controller.delta = {self.gains.delta.tolist()}; choose a delta that keeps B full rank"
            )

    def alpha(self, ref, p, R, v, w) -> np.ndarray:
        """alpha of Step 3 at one state (for tests and diagnostics)."""
        return self(ref, p, R, v, w).alpha

    def check_assumption2(self, ref, p, R, v, w):
        """Raise RankError unless B (3) has full rank at this state."""
        self(ref, p, R, v, w)

    def step(self, ref, p, R, v, w, u1_flow: float = np.nan) -> tuple[np.ndarray, np.ndarray]:
        """The runner's fast path: (u, info) as ``__call__`` computes them, without the wrapper.

        ``u1_flow`` is the u1 the flow that alpha-dot follows is driven by (NaN: alpha_1,
        the law's own (8); the applied u1 under saturation, see ``mjtrack.sim.hotloop``).

        Raises
        ------
        RankError
            If B is singular here.
        """
        # law_of with the constants unpacked once: the same compiled entry the loop calls, so a
        # first run generates the law's code once for Python and once for the loop, not more.
        u, info = self.kernel.law_of(self._F, ref, p, R, v, w, float(u1_flow))
        # |det B| against the scale of B, then sigma_min from B B', as the loop tests them, before an SVD
        if not info[self._rank_at] > self.rank_tol and \
                not surely_full_rank(info[self._slices["B"][0]:], *self._B_shape, self.rank_tol):
            self.check_rank(LawOutput(u, info, self).B)
        return u, info

    # --- the controller protocol (mjtrack.control.protocol) --------------------------------------

    def reset(self) -> None:
        """The start of a run: the law is static, so there is nothing to reset."""

    def compute(self, t, p, R, v, w, ref, model) -> np.ndarray:
        """u = [u1 (8), u2 (10)] at this state, as the protocol asks (``model`` is the one this law was
        built on). The runner calls the compiled loop instead; this is the same law, from Python."""
        return self.step(ref, p, R, v, w)[0]

    def __call__(self, ref, p, R, v, w, u1_flow: float = np.nan) -> LawOutput:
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
        return LawOutput(*self.step(ref, p, R, v, w, u1_flow), self)
