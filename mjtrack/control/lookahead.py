"""A baseline for planar vehicles: look-ahead-point (hand-position) feedback linearisation.

The point h = p + b R e1, a distance b ahead of the centre of mass along the body's x axis, is
made to track p_d exactly. This is the classic output of the unicycle's input-output
linearisation (Siciliano, Sciavicco, Villani and Oriolo, *Robotics: Modelling, Planning and
Control*, Springer 2009, Ch. 11, trajectory tracking through a point B at distance b along the
sagittal axis), taken to force and torque inputs as in Lawton, Beard and Young, "A decentralized
approach to formation maneuvers", IEEE Trans. Robotics and Automation 19(6), 2003 (the "hand
position" of a dynamic unicycle). With (1)-(2) of the paper, for a planar vehicle,

    h'  = R (v + b w e2)
    h'' = R (S(w)(v + b w e2) + v' + b w' e2),     v' = a_v + M^-1 g1 u1,   w' = a_w + J^-1 G2 u2

where (a_v, a_w) are the accelerations at zero input, from the vehicle's nominal model. Asking
h'' = p_d'' + k_d (p_d' - h') + k_p (p_d - h) gives two linear equations in (u1, u2), solvable
whenever b != 0 and g1 has a surge component: the error p_d - h then obeys e'' + k_d e' + k_p e = 0
and decays exponentially, and the centre of mass settles a distance b behind p_d (|p - p_d| -> b),
which is the method's price; the unactuated sway is internal dynamics, stable for b > 0 going
forward on a damped hull (the hovercraft, the ship). It claims nothing for spatial vehicles.
"""

from __future__ import annotations

import numpy as np

from ..errors import ConfigError
from . import compiled
from .gains import positive
from .protocol import Controller


class LookAhead(Controller):
    """h = p + b R e1 tracks p_d with h'' = p_d'' + k_d (p_d' - h') + k_p (p_d - h).

    Parameters
    ----------
    b : float
        Look-ahead distance (m), > 0.
    kp, kd : float
        Gains of the error dynamics e'' + kd e' + kp e = 0 (1/s^2, 1/s), > 0.
    """

    def __init__(self, b: float = 0.2, kp: float = 1.0, kd: float = 2.0):
        self.b, self.kp, self.kd = (positive(f"controller.params.{name}", value)
                                    for name, value in (("b", b), ("kp", kp), ("kd", kd)))

    def hand(self, p, R, v, w):
        """(h, h') for the state."""
        b = self.b
        return p + b * R[:, 0], R @ (v + b * w[0] * np.array([0.0, 1.0]))

    def check(self, model) -> None:
        """ConfigError unless the vehicle is planar with a surge input (the input map is then invertible)."""
        if model.dim != 2:
            raise ConfigError("controller.type", f"lookahead is for planar vehicles; this one is {model.dim}-D")
        if abs(np.linalg.solve(model.M, model.g1)[0]) < 1e-12:
            raise ConfigError("controller.type", "lookahead needs u1 to reach the surge axis (g1 . e1 != 0)")

    def compute(self, t, p, R, v, w, ref, model):
        return compiled.for_model(model).step(compiled.LOOKAHEAD, self.constants(model), _NO_STATE, t, ref, p, R, v, w)

    def kernel(self, model, ref0):
        """(kind, P, X) for the compiled loop (``mjtrack.control.compiled``): the law with no state."""
        return compiled.LOOKAHEAD, self.constants(model), _NO_STATE

    def constants(self, model) -> np.ndarray:
        """``compiled.lookahead``'s P: b, k_p, k_d and d(R' h'')/du = [M^-1 g1, b e2 (J^-1 G2)_z], the same at
        every state (made once per model)."""
        if getattr(self, "_map_for", None) is not model:
            gain_w = np.linalg.solve(model.J, model.G2)[0]
            e2 = np.array([0.0, 1.0])
            B = np.column_stack((np.linalg.solve(model.M, model.g1), *(self.b * e2 * g for g in gain_w)))
            self._P = compiled.pack(model, self.b, self.kp, self.kd, B.shape[1], B)
            self._map_for = model
        return self._P


#: The state of a law without one (``compiled.step``'s X).
_NO_STATE = np.zeros(0)
