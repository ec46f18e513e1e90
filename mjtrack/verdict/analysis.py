"""Closed-form predictions of the closed loop, used by tests and the docs.

For a planar vehicle whose M = m I (so Gamma of (4) vanishes and B is
constant), tracking a circle at angular rate w_d, the closed loop (8), (10)
has a relative equilibrium in which e, phi and z2 are constant in the body
frame and w = w_d. From the error dynamics of Section 3:

    e'  = -S(w) e + phi + delta - k_e M^-1 e                         = 0   (Step 1 with (6))
    M phi' = S(M phi) w - M^-1 e - M^-1 K_phi phi [- D_v phi] + B_b z2 = 0   (Step 3 with u1 = alpha_1)
    J z2' = -(1/c) B_b' M phi - K_z2 z2 [- d_w z2]                    = 0   (Step 4 with (10))

The bracketed terms are Section 5's form (h_form = "section5"): -D_v phi kept
out of h, and -d_w z2 out of u2, as damping (paper-notes H2). z2 is not zero
there: the cross term B_b' M phi holds it. Solving the linear system gives
the steady error the engine must reproduce.
"""

from __future__ import annotations

import numpy as np

from ..control.gains import Gains
from ..errors import ConfigError, MjtrackError
from ..support.validate import finite_array
from ..support.geometry import omega_hat, skew
from ..vehicles.dynamics import accelerations


def planar_relative_equilibrium(gains: Gains, m, turn_rate: float, d_v: float | None = None,
                                d_w: float | None = None, J: float | None = None) -> dict[str, np.ndarray]:
    """Steady (e, phi, z2) of the planar closed loop on a circle at ``turn_rate`` rad/s.

    Parameters
    ----------
    gains : Gains
        The law's parameters (k_e, K_phi, K_z2, delta, z2 weight c, and the form of h and u2).
    m : float or VehicleModel
        Mass, with M = m I2; or the planar vehicle model itself (a hovercraft), whose m, d_v, d_w
        and J are then used unless given.
    turn_rate : float
        The reference's angular rate w_d (0 for a straight line).
    d_v, d_w : float
        The damping D_v = d_v I and d_w that Section 5's form keeps: required for that form,
        ignored in Section 3's.
    J : float, optional
        Yaw inertia; given, the slowest decay rate around the equilibrium is computed too.

    Returns
    -------
    dict
        ``e``, ``phi`` (2-vectors) and ``z2`` (1-vector) at the equilibrium, and ``slowest_rate``
        (1/s, NaN without J), the smallest decay rate -Re(lambda) of the error system around it:
        a transient of size c0 is down to about c0 exp(-slowest_rate t) after t seconds.
    """
    if hasattr(m, "params"):  # a vehicle model: read the numbers it holds
        prm = m.params
        d_v = prm["d_v"] if d_v is None else d_v
        d_w = prm["d_w"] if d_w is None else d_w
        J = prm["J"] if J is None else J
        m = prm["m"]
    M = m * np.eye(2)
    Minv = np.eye(2) / m
    S = omega_hat(np.array([turn_rate]))
    Bb = skew(M @ gains.delta)  # Gamma = 0 when M = m I
    split = gains.h_form == "section5"
    if split and (d_v is None or d_w is None):
        raise ValueError("Section 5's form keeps the damping: pass d_v and d_w")
    Dv = d_v * np.eye(2) if split else np.zeros((2, 2))
    Dw = np.array([[d_w]]) if split else np.zeros((1, 1))
    A = np.block([
        [-S - gains.ke * Minv, np.eye(2), np.zeros((2, 1))],
        [-Minv / gains.phi_weight, -m * S - Minv @ gains.K_phi - Dv, Bb],
        [np.zeros((1, 2)), -Bb.T @ M * (gains.phi_weight / gains.z2_weight), -gains.K_z2 - Dw],
    ])
    x = np.linalg.solve(A, np.concatenate((-gains.delta, np.zeros(3))))
    rate = float("nan")
    if J is not None:  # the rows above are e', M phi' and J z2': divide to get the state matrix
        Astate = A / np.array([1.0, 1.0, m, m, J])[:, None]
        rate = float(-np.linalg.eigvals(Astate).real.max())
    return {"e": x[:2], "phi": x[2:4], "z2": x[4:], "slowest_rate": rate}


# --- how fast the closed loop is, against the control period --------------------------------------

#: Largest (fastest closed-loop rate) x (control period) that ``mjtrack run`` accepts without a warning.
#: A zero-order hold of period T adds a delay of about T/2; for a mode at rate |lambda| that is a phase
#: lag of |lambda| T / 2 rad, and forward-Euler-like sampling of a real mode is unstable past |lambda| T = 2.
#: 0.5 keeps the lag under 15 degrees (calibrated in docs/paper-notes.md N9 against runs that hold and blow up).
SAMPLING_LIMIT = 0.5


def closed_loop_jacobian(setup, t: float = 0.0, qpos=None, qvel=None, law=None) -> np.ndarray:
    """The Jacobian of the continuous closed loop x' = F(x, law(x)) at a state (default: the initial one).

    The state is x = (p, eta, v, w), with R = R0 exp(S(eta)) for a spatial vehicle (eta = 0 at
    the point, so x has 2n + n_w entries and no quaternion constraint) and the yaw angle for a
    planar one. The plant is the vehicle's true model, the input the law (with its nominal
    model, or ``law`` if given), both at time ``t``. Central differences with relative steps of 1e-6.
    """
    from ..plants.base import layout_for
    from scipy.linalg import expm

    veh = setup.vehicle.model
    law = law or setup.law
    layout = layout_for(veh.dim)
    qpos = setup.qpos0 if qpos is None else qpos
    qvel = setup.qvel0 if qvel is None else qvel
    st = layout.from_generalized(t, qpos, qvel)
    n, nw = veh.dim, len(st.w)
    ref = setup.reference(t)

    def F(x):
        p, eta, v, w = x[:n], x[n:n + nw], x[n + nw:2 * n + nw], x[2 * n + nw:]
        if n == 2:
            R = layout.rotation(np.array([0.0, 0.0, st.qpos[2] + eta[0]]))
            eta_dot = w
        else:
            R = st.R @ expm(skew(eta))
            eta_dot = w + 0.5 * np.cross(eta, w)  # the inverse right Jacobian of SO(3), to first order
        u, _ = law.step(ref, p.copy(), R, v.copy(), w.copy())
        vd, wd = accelerations(veh, v, w, R, u)
        return np.concatenate((R @ v, eta_dot, vd, wd))

    x0 = np.concatenate((st.p, np.zeros(nw), st.v, st.w))
    Jac = np.empty((len(x0), len(x0)))
    for i in range(len(x0)):
        h = 1e-6 * max(1.0, abs(x0[i]))
        xp, xm = x0.copy(), x0.copy()
        xp[i] += h
        xm[i] -= h
        Jac[:, i] = (F(xp) - F(xm)) / (2 * h)
    return Jac


#: Control periods the held-input model is advanced before Section 5's form is linearised: its split
#: D(v) phi has a kink at every v_i = 0 (paper-notes A8), so a start at rest has no Jacobian.
FLOW_PERIODS = 3


def continuous_estimate(setup) -> dict | None:
    """The closed loop's fastest rate near the start, against the control period, for the form that runs.

    Section 3's form is smooth and is linearised at the initial state. Section 5's keeps -D(v) phi,
    whose quadratic drag |v| v has a kink at every v_i = 0: at rest a central difference straddles
    it, and Section 3's form stood in (issue 20: a 25.5 kg AUV that Section 5's form blows up at a
    0.5 ms step was estimated at Section 3's 645 /s, rate x period 0.32). Section 5's form is
    linearised instead at the ends of its first ``FLOW_PERIODS`` control periods along the true
    model with the law's input held, where v is off the kink, and the fastest of those is reported.

    An estimate is advice, never a reason for a run to fail: where the Jacobian is not finite (a start
    of 1e300 m, gains whose products overflow, a held input that blows the model up within its first
    periods) the estimate is unavailable, with why, and the run goes on.

    Returns
    -------
    dict or None
        ``fastest_rate_per_s`` (the largest |eigenvalue| of ``closed_loop_jacobian`` over the states
        used), ``control_period_s``, ``rate_times_period``, ``suggested_period_s``
        (SAMPLING_LIMIT / rate), ``limit``, ``at_s`` (the times linearised at) and ``unavailable``
        (None, or why the first three are None); None for a controller without a law (open loop).
    """
    if setup.law is None:
        return None
    period = setup.control_every * setup.timestep
    states = [(0.0, setup.qpos0, setup.qvel0)]
    rate, why = 0.0, None
    with np.errstate(all="ignore"):  # an overflow is found below, as a Jacobian that is not finite
        try:
            if setup.law.gains.h_form == "section5":
                states = _along_the_flow(setup, period, FLOW_PERIODS)
            for t, qpos, qvel in states:
                jac = finite_array("sampling_estimate", closed_loop_jacobian(setup, t=t, qpos=qpos, qvel=qvel),
                                   f"the closed loop's Jacobian at t = {t:g} s")
                eig = np.linalg.eigvals(jac)
                rate = max(rate, float(np.abs(eig).max()) if np.isfinite(eig).all() else float("inf"))
        except ConfigError as exc:
            why = f"{exc.message} (the state or the law left double precision's range near the start)"
        except (ArithmeticError, ValueError, MjtrackError) as exc:  # LinAlgError is a ValueError
            why = f"the closed loop could not be linearised near the start: {exc}"
    if why is not None:
        return {"fastest_rate_per_s": None, "control_period_s": period, "rate_times_period": None,
                "suggested_period_s": None, "limit": SAMPLING_LIMIT, "at_s": [float(t) for t, _, _ in states],
                "unavailable": why}
    return {"fastest_rate_per_s": rate, "control_period_s": period, "rate_times_period": rate * period,
            "suggested_period_s": SAMPLING_LIMIT / rate if rate > 0 else float("inf"), "limit": SAMPLING_LIMIT,
            "at_s": [float(t) for t, _, _ in states], "unavailable": None}


def _along_the_flow(setup, period: float, count: int) -> list:
    """(t, qpos, qvel) at the ends of the first ``count`` control periods: the true model, the law's input held
    and clipped as the runner clips it."""
    from ..plants.base import layout_for
    from ..plants.ode import HeldRK4

    veh = setup.vehicle.model
    layout = layout_for(veh.dim)
    plant = HeldRK4(veh, layout, period)
    plant.reset(setup.qpos0, setup.qvel0)
    lo, hi, clip = setup.command_limits()
    out, t = [], 0.0
    for k in range(count):
        st = plant.state()
        u, _ = setup.law.step(setup.reference(t), st.p, st.R, st.v, st.w)
        command = veh.actuators.commands(u)
        plant.step(np.clip(command, lo, hi) if clip else command)
        t = (k + 1) * period
        out.append((t, *plant.generalized()))
    return out


def weights_hint(setup, est: dict) -> dict | None:
    """What V3's weights would do for a loop too fast for its control period (paper-notes N11).

    At the paper's b = c = 1, V3 adds metres squared to momenta squared, and alpha carries a spring
    of stiffness M^-1 on e: on a light vehicle that alone makes the loop stiff. The estimate is rerun
    with b = 1/|M|^2 and c = 1/|J_a| (the weights that make V3 metres and metres per second), and
    returned only if it is at least twice slower.

    Returns
    -------
    dict or None
        ``phi_weight`` (b), ``z2_weight`` (c), and that law's ``fastest_rate_per_s`` and ``rate_times_period``.
    """
    from dataclasses import replace

    from ..control.law import AguiarHespanha

    law = setup.law
    if law is None or (law.gains.phi_weight, law.gains.z2_weight) != (1.0, 1.0) or not est.get("fastest_rate_per_s"):
        return None
    model = setup.controller_model
    b = 1.0 / float(np.linalg.norm(model.M, 2)) ** 2
    c = 1.0 / float(np.linalg.norm(np.atleast_2d(model.J[np.ix_(model.actuated, model.actuated)]), 2))
    if max(abs(np.log10(b)), abs(np.log10(c))) < 1.0:
        return None  # weights within 10x of 1 change little
    other = AguiarHespanha(law.vehicle, replace(law.gains, phi_weight=b, z2_weight=c), law.rank_tol)
    alt = continuous_estimate(replace(setup, law=other))
    if alt is None or alt["unavailable"] or not alt["fastest_rate_per_s"] < 0.5 * est["fastest_rate_per_s"]:
        return None
    return {"phi_weight": b, "z2_weight": c, "fastest_rate_per_s": alt["fastest_rate_per_s"],
            "rate_times_period": alt["rate_times_period"]}


# --- the spatial helix ------------------------------------------------------------------------------


def helix_relative_equilibrium(setup, guess=None) -> dict:
    """The closed loop's relative equilibrium on a helix, for a spatial vehicle (the AUV of Section 5.2).

    A helix p_d(t) = c + [r cos(W t), r sin(W t), k t] and the vehicle's equations (gravity along z, no
    current) are invariant under a turn about the helix axis by W t with a climb k t. A relative
    equilibrium is a state x0 whose closed-loop motion is that symmetry applied to x0: v and w constant in
    the body frame, w = R0' (0, 0, W), and p(t), R(t) turned and lifted with the reference. It solves

        R0 v = W e3 x (p0 - c) + k e3,    v'(x0, u(x0)) = 0,    w'(x0, u(x0)) = 0,

    nine equations in p0, R0 and v, with u the law (its nominal model) and v', w' the true model's (2).
    In it the inputs are constant in the body frame, so a zero-order hold changes nothing there: a sampled
    run must settle on it as exactly as its integrator allows.

    Parameters
    ----------
    setup : Setup
        A helix scenario with the aguiar-hespanha controller.
    guess : (qpos, qvel), optional
        A starting point for the solve (default: on the reference, heading along it at its speed).

    Returns
    -------
    dict
        ``e`` (body-frame error), ``error`` = |e|, ``qpos``, ``qvel`` and ``residual`` (max |equation|).
    """
    from ..control.references import Helix

    ref_obj = setup.reference
    if not isinstance(ref_obj, Helix):
        raise ValueError("helix_relative_equilibrium needs a helix reference")
    return _relative_equilibrium(setup, 2.0 * np.pi / ref_obj.period, ref_obj.climb_rate, ref_obj.center, guess)


def setpoint_equilibrium(setup, qpos_guess) -> dict:
    """The closed loop's fixed point at a set point (Remark 1), for a spatial vehicle.

    The special case W = k = 0 of ``helix_relative_equilibrium``: v = 0, w = 0 and v' = w' = 0 under the
    law. A set point has many attitudes to rest in, so the solve starts from ``qpos_guess`` (a run's end,
    say) and returns the fixed point nearest it.
    """
    return _relative_equilibrium(setup, 0.0, 0.0, np.zeros(3), (np.asarray(qpos_guess, float), np.zeros(6)))


def _relative_equilibrium(setup, Wz, k, centre, guess) -> dict:
    from scipy.optimize import least_squares
    from scipy.spatial.transform import Rotation

    from ..support.geometry import rot_to_quat
    from ..plants.base import layout_for

    if setup.vehicle.model.dim != 3 or setup.law is None:
        raise ValueError("a relative equilibrium here needs a spatial vehicle and the aguiar-hespanha law")
    veh, law = setup.vehicle.model, setup.law
    layout = layout_for(3)
    ref = setup.reference(0.0)
    e3 = np.array([0.0, 0.0, 1.0])
    if guess is None:
        heading = ref[1] / np.linalg.norm(ref[1])
        yaw, pitch = np.arctan2(heading[1], heading[0]), -np.arcsin(heading[2])
        R_guess = Rotation.from_euler("ZYX", [yaw, pitch, 0.0]).as_matrix()
        p_guess, v_guess = ref[0], np.array([np.linalg.norm(ref[1]), 0.0, 0.0])
    else:
        st = layout.from_generalized(0.0, *guess)
        p_guess, R_guess, v_guess = st.p, st.R, st.v

    def unpack(x):
        R = R_guess @ Rotation.from_rotvec(x[3:6]).as_matrix()
        return x[:3], R, x[6:9]

    def residual(x):
        p, R, v = unpack(x)
        w = R.T @ (Wz * e3)
        out = law(ref, p, R, v, w)
        vd, wd = accelerations(veh, v, w, R, out.u)
        kin = R @ v - (np.cross(Wz * e3, p - centre) + k * e3)
        return np.concatenate((kin, vd, wd))

    x0 = np.concatenate((p_guess, np.zeros(3), v_guess))
    sol = least_squares(residual, x0, xtol=1e-15, ftol=1e-15, gtol=1e-15, max_nfev=2000)
    p, R, v = unpack(sol.x)
    w = R.T @ (Wz * e3)
    e = R.T @ (p - ref[0])
    return {"e": e, "error": float(np.linalg.norm(e)), "qpos": np.concatenate((p, rot_to_quat(R))),
            "qvel": np.concatenate((R @ v, w)), "residual": float(np.abs(sol.fun).max())}
