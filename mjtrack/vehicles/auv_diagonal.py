"""The AUV's diagonal (Fossen) hydrodynamics: Section 5.2's model, the controller's mismatch case.

Rigid body, added mass and buoyancy are the MJCF's (``mjtrack.vehicles.auv``); the hydrodynamic
forces are Section 5.2's diagonal linear-plus-quadratic drag, identified from MuJoCo towing runs
(``mjtrack.vehicles.identify``), without MuJoCo's Kutta and Magnus lift. Its own module, because a
vehicle's compiled forces are a module's four functions (``mjtrack.vehicles.slot``).
"""

from __future__ import annotations

import numpy as np

from ..support._jit import njit
from . import auv
from .auv import PARAMS, Auv, buoyancy_moment
from .base import check_scale

#: (n, n_w, n_a) of ``mjtrack.vehicles.slot``: the AUV's.
DIMS = auv.DIMS
#: The twelve coefficients after PARAMS in the diagonal model's parameter vector (mjtrack.vehicles.identify).
DIAGONAL = tuple(f"{a}_{k}" for a in ("u", "v", "w", "p", "q", "r") for k in ("lin", "quad"))


@njit
def _coef(c, x, i):
    """X + X_|x|x |x| on axis i, |x| written sqrt(x^2) so that complex steps pass through."""
    return c[2 * i] + c[2 * i + 1] * np.sqrt(x[i] * x[i])


@njit
def _diag_drag_to(D, c, x, z):
    """diag(X + X_|x|x |x|) + z into D (z: a zero of another argument's dtype)."""
    for i in range(3):
        for j in range(3):
            D[i, j] = _coef(c, x, i) + z if i == j else x[0] * 0.0 + z


@njit
def damping_to(D, prm, v):
    _diag_drag_to(D, prm[15:21], v, 0.0)


@njit
def angular_damping_to(Dw, prm, v, w):
    _diag_drag_to(Dw, prm[21:27], w, v[0] * 0.0)


@njit
def forces_v_to(fv1, fv2, prm, v, R):
    """(f_v1, f_v2) = (-D_v1(v) v + R'(0, 0, B - W), 0): no lift, no coupling (Section 5.2's model)."""
    c = prm[15:21]
    for i in range(3):
        fv1[i] = -(_coef(c, v, i) * v[i]) + (prm[11] - prm[10]) * R[2, i]
        for j in range(3):
            fv2[i, j] = 0.0


@njit
def forces_w_to(fw, prm, v, w, R):
    """f_w = -D_v2(w) w + S(r_B) R'(0, 0, B)."""
    c, b = prm[21:27], buoyancy_moment(prm, R)
    z = v[0] * 0.0
    for i in range(3):
        fw[i] = -(_coef(c, w, i) * w[i]) + b[i] + z


class AuvDiagonal(Auv):
    """The AUV with Section 5.2's diagonal linear-plus-quadratic drag, identified from MuJoCo towing runs.

    Rigid body, added mass and buoyancy are the MJCF's; only the hydrodynamic forces differ from the
    plant's (no Kutta or Magnus lift, no coupling): ``controller.model.hydrodynamics = "diagonal"``.
    """

    name = "auv_diagonal"
    #: controller.model.hydrodynamics = "diagonal" picks this model in place of an ``Auv`` (its ``variant``).
    hydrodynamics = "diagonal"
    variant_of = Auv

    def __init__(self, *args, coefficients: dict, **kwargs):
        super().__init__(*args, **kwargs)
        self.coefficients = dict(coefficients)
        self.params.update(self.coefficients)
        self.prm = np.concatenate((self.prm, [self.coefficients[k] for k in DIAGONAL]))

    @classmethod
    def variant(cls, auv: Auv, mjmodel) -> "AuvDiagonal":
        """``auv`` with the diagonal drag identified from the compiled ``mjmodel`` (mjtrack.vehicles.identify)."""
        from .identify import identify

        return cls.from_auv(auv, identify(mjmodel))

    @classmethod
    def from_auv(cls, auv: Auv, coefficients: dict) -> "AuvDiagonal":
        p = auv.params
        return cls(p["m"], p["J_RB"], p["M_A"], p["J_A"], {k: p[k] for k in PARAMS[:10]}, p["W"], p["B"], p["r_B"],
                   auv.actuators, coefficients=coefficients)

    def perturbed(self, **scales):
        drag = check_scale("drag_scale", scales.pop("drag_scale", 1.0))
        base = Auv.perturbed(self, **scales)
        return AuvDiagonal.from_auv(base, {k: v * drag for k, v in self.coefficients.items()})
