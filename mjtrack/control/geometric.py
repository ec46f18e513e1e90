"""A baseline for vehicles with thrust along one body axis and three torques: the geometric controller on SE(3).

Lee, Leok and McClamroch, "Geometric tracking control of a quadrotor UAV on SE(3)", IEEE CDC
2010, with z up (their e3 points down) and the gains per unit mass and inertia:

    e_x = p - p_d,   e_v = R v - p_d'
    F   = m (-k_x e_x - k_v e_v + g e3 + p_d'')          the thrust vector wanted, world frame
    u1  = F . R e3                                        (their f)
    b3d = F / |F|,  b2d = b3d x b1c / |b3d x b1c|,  R_d = [b2d x b3d, b2d, b3d]   (b1c = e1: heading x)
    e_R = vee(R_d' R - R' R_d) / 2,   e_w = w - R' R_d w_d,   w_d = vee(R_d' dR_d/dt)
    u2  = -J (k_R e_R + k_w e_w) + w x J w - J S(w) R' R_d w_d          (their M, with w_d' = 0)

dR_d/dt follows from dF/dt, which needs de_v/dt = a - p_d'': a is the acceleration the nominal
model gives at this state under this u1, and the reference supplies its own third derivative.
Two departures from the paper: w_d' is taken as zero (it needs the reference's fourth derivative,
which mjtrack's references do not carry), and k_R, k_w multiply J (the paper's gains for its
4.34 kg vehicle, k_x = 16 m, k_v = 5.6 m, k_R = 8.81, k_w = 2.54 with J_xx = 0.082 kg m^2, are the defaults here,
scaled: k_R = 8.81 / 0.082, k_w = 2.54 / 0.082). The gravity g e3 is read from the vehicle's nominal model, as minus its acceleration at rest with no input.
The paper proves exponential stability of (e_x, e_v, e_R, e_w) = 0 for the exact model; the
vehicle's drag, which the law leaves out, leaves a small steady error.
"""

from __future__ import annotations

import numpy as np

from ..errors import ConfigError
from ..vehicles.dynamics import accelerations
from . import compiled
from .gains import positive
from .protocol import Controller

E3 = np.array([0.0, 0.0, 1.0])


class GeometricSE3(Controller):
    """Lee, Leok and McClamroch's (2010) tracking controller (see the module's notes).

    Parameters
    ----------
    kx, kv : float
        Position and velocity gains per unit mass (1/s^2, 1/s).
    kR, kw : float
        Attitude and angular-rate gains per unit inertia (1/s^2, 1/s).
    """

    def __init__(self, kx: float = 16.0, kv: float = 5.6, kR: float = 8.81 / 0.082, kw: float = 2.54 / 0.082):
        self.kx, self.kv, self.kR, self.kw = (positive(f"controller.params.{name}", value)
                                              for name, value in (("kx", kx), ("kv", kv), ("kR", kR), ("kw", kw)))

    def check(self, model) -> None:
        """ConfigError unless u1 is a thrust along body z and u2 the three body torques (a quadrotor's B)."""
        if model.dim != 3 or not np.allclose(model.g1, E3) or model.G2.shape != (3, 3) or \
                not np.allclose(model.G2, np.eye(3)) or not np.allclose(model.M, model.M[0, 0] * np.eye(3)):
            raise ConfigError("controller.type", "geometric-se3 needs u1 a thrust along body z and u2 three "
                                                 "body torques (g1 = e3, G2 = I, M = m I)")

    def compute(self, t, p, R, v, w, ref, model):
        return compiled.for_model(model).step(compiled.GEOMETRIC, self.constants(model), _NO_STATE, t, ref, p, R,
                                              v, w)

    def kernel(self, model, ref0):
        """(kind, P, X) for the compiled loop (``mjtrack.control.compiled``): the law with no state."""
        return compiled.GEOMETRIC, self.constants(model), _NO_STATE

    def constants(self, model) -> np.ndarray:
        """``compiled.geometric``'s P: the gains, m, and the acceleration at rest, level, with no input,
        -g e3 (made once per model)."""
        if getattr(self, "_rest_for", None) is not model:
            zero = np.zeros(3)
            rest = accelerations(model, zero, zero, np.eye(3), np.zeros(4))[0]
            self._P = compiled.pack(model, self.kx, self.kv, self.kR, self.kw, model.M[0, 0], rest)
            self._rest_for = model
        return self._P


#: The state of a law without one (``compiled.step``'s X).
_NO_STATE = np.zeros(0)
