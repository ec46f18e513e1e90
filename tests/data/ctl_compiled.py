"""A user's controller compiled with numba: mjtrack's loop calls its step without Python."""

import math

import numpy as np
from numba import njit


@njit(cache=True)
def step(kind, P, X, t, ref, p, R, v, w):
    """Pursuit for a planar vehicle: a surge force on the reference's distance and speed ahead, a yaw torque
    on its bearing."""
    kp, kd, k_psi, k_r = P[0], P[1], P[2], P[3]
    dx, dy = ref[0, 0] - p[0], ref[0, 1] - p[1]
    ahead, left = R[0, 0] * dx + R[1, 0] * dy, R[0, 1] * dx + R[1, 1] * dy  # R' (p_d - p)
    speed = R[0, 0] * ref[1, 0] + R[1, 0] * ref[1, 1]  # p_d' along the body x axis: the surge to match
    u = np.empty(2)
    u[0] = kp * ahead + kd * (speed - v[0])
    u[1] = k_psi * math.atan2(left, ahead) - k_r * w[0]
    X[0] += 1.0  # X is the controller's own state, kept between calls: here, the calls so far
    return u


class Pursuit:
    def __init__(self, kp=1.0, kd=2.0, k_psi=0.5, k_r=0.5):
        self.P = np.array([kp, kd, k_psi, k_r], dtype=float)
        self.X = np.zeros(1)

    def reset(self):
        self.X[:] = 0.0

    def compute(self, t, p, R, v, w, ref, model):  # from Python: the same compiled step
        return step(1, self.P, self.X, t, ref, p, R, v, w)

    def kernel(self, model, ref0):  # what the loop calls instead: this module's step, P and X
        return __name__, self.P, self.X


class NoStep(Pursuit):
    def kernel(self, model, ref0):
        return "math", self.P, self.X


@njit(cache=True)
def _three(kind, P, X, t, ref, p, R, v, w):
    return np.zeros(3)


@njit(cache=True)
def _divides(kind, P, X, t, ref, p, R, v, w):
    return np.full(2, 1.0 / (t - t)) if t > 0.05 else np.zeros(2)  # numba raises ZeroDivisionError here


class ThreeInputs(Pursuit):  # for a two-input vehicle: the loop refuses the answer
    def kernel(self, model, ref0):
        return "ctl_compiled_three", self.P, self.X


class Divides(Pursuit):  # raises inside the loop at t = 0.06 s
    def kernel(self, model, ref0):
        return "ctl_compiled_divides", self.P, self.X


class Infinite(Pursuit):  # answers +inf from t = 0.051 s: the loop must call the run non-finite there
    def kernel(self, model, ref0):
        return "ctl_compiled_inf", self.P, self.X
