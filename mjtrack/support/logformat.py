"""The columns of log.csv: what the runner writes and what the scenario's size check counts."""

from __future__ import annotations


#: log.csv's row by blocks, in order, each with its size in terms of dim (p's), n_w (w's: 1 planar, 3 spatial),
#: n_u2 (the torques), n_act (the actuators) and nq (len(qpos)): the one declaration of the row, from which
#: ``log_columns`` names the columns and ``row_layout`` places the blocks. Each block is a kind of ``describe``.
ROW = (("t", "1"), ("p", "dim"), ("attitude", "n_w"), ("p_d", "dim"), ("pdot_d", "dim"), ("e", "dim"), ("v", "dim"),
       ("w", "n_w"), ("u1", "1"), ("u2", "n_u2"), ("ctrl", "n_act"), ("V3", "1"), ("V3_dot", "1"),
       ("sigma_min_B", "1"), ("qpos", "nq"))


def row_layout(dim: int, n_u2: int, n_act: int, nq: int) -> dict[str, tuple[int, int]]:
    """block -> (start, stop) of each of ``ROW``'s blocks in a row of log.csv."""
    sizes = {"1": 1, "dim": dim, "n_w": 1 if dim == 2 else 3, "n_u2": n_u2, "n_act": n_act, "nq": nq}
    out, k = {}, 0
    for block, of in ROW:
        out[block] = (k, k + sizes[of])
        k += sizes[of]
    return out


#: frames.npy's row (a video's frame), in order, sizes as ``ROW``'s: the time, p_d, ||p - p_d|| and qpos. The
#: compiled loop writes it (``mjtrack.sim.loop.advance``), ``mjtrack.outputs.video.frame_rows`` rebuilds it from
#: a log, and ``mjtrack.outputs.summary.read_run`` checks a saved one's width by it.
FRAME = (("t", "1"), ("p_d", "dim"), ("err", "1"), ("qpos", "nq"))


def frame_layout(dim: int, nq: int) -> dict[str, tuple[int, int]]:
    """block -> (start, stop) of each of ``FRAME``'s blocks in a frame row."""
    sizes = {"1": 1, "dim": dim, "nq": nq}
    out, k = {}, 0
    for block, of in FRAME:
        out[block] = (k, k + sizes[of])
        k += sizes[of]
    return out


def log_columns(dim: int, actuator_names: tuple[str, ...], nq: int, n_u2: int) -> list[str]:
    """Column names of log.csv for an n-dimensional vehicle with ``n_u2`` torques: ``ROW``'s blocks, named."""
    axes = "xyz"[:dim]
    names = {"p": axes, "attitude": ("yaw",) if dim == 2 else ("roll", "pitch", "yaw"),
             "p_d": [f"{a}_d" for a in axes], "pdot_d": [f"{a}dot_d" for a in axes], "e": [f"e_{a}" for a in axes],
             "v": ("u", "v", "w")[:dim], "w": ("r",) if dim == 2 else ("p", "q", "r"),
             "u2": [f"u2_{i}" for i in range(n_u2)], "ctrl": [f"ctrl_{n}" for n in actuator_names],
             "qpos": [f"qpos_{i}" for i in range(nq)]}
    out = []
    for block, (start, stop) in row_layout(dim, n_u2, len(actuator_names), nq).items():
        named = list(names.get(block, (block,)))  # a block of one is named by its kind
        assert len(named) == stop - start, block  # ROW's size and the names' count are one
        out += named
    return out


#: (unit, meaning) of each kind of log.csv column; ``describe`` fills in the axis or index.
_MEANINGS = {
    "t": ("s", "time"),
    "p": ("m", "vehicle position p, world frame"),
    "attitude": ("rad", "attitude, R = Rz(yaw) Ry(pitch) Rx(roll) body to world (planar: the heading, unwrapped)"),
    "p_d": ("m", "desired position p_d(t), world frame"),
    "pdot_d": ("m/s", "desired velocity p_d'(t), world frame"),
    "e": ("m", "position error e = R' (p - p_d), in the BODY frame (the paper's (3)); ||e|| = ||p - p_d||"),
    "v": ("m/s", "linear velocity v, body frame"),
    "w": ("rad/s", "angular velocity w, body frame"),
    "u1": ("N", "the law's force input u1 (along g1), as the actuators deliver it"),
    "u2": ("N m", "the law's torque input u2, component"),
    "ctrl": ("actuator units", "the command held on actuator (its MJCF ctrlrange units)"),
    "V3": ("mixed", "the Lyapunov function V3 of Section 3 (its terms weighted by the gains), at the control step"),
    "V3_dot": ("mixed/s", "dV3/dt along the nominal model, (11)"),
    "sigma_min_B": ("-", "smallest singular value of B, the law's rank check (Section 3)"),
    "qpos": ("MuJoCo", "MuJoCo's qpos, entry"),
}


def describe(columns: list[str]) -> dict[str, dict[str, str]]:
    """column -> {"unit", "meaning"} for log.csv's ``columns`` (written beside it as log.columns.json)."""
    out = {}
    for c in columns:
        if c in ("t", "u1", "V3", "V3_dot", "sigma_min_B"):
            kind, what = c, ""
        elif c in ("x", "y", "z"):
            kind, what = "p", c
        elif c in ("roll", "pitch", "yaw"):
            kind, what = "attitude", c
        elif c.endswith("dot_d"):
            kind, what = "pdot_d", c[0]
        elif c.endswith("_d"):
            kind, what = "p_d", c[0]
        elif c.startswith("e_"):
            kind, what = "e", c[2:]
        elif c in ("u", "v", "w"):
            kind, what = "v", c
        elif c in ("p", "q", "r"):
            kind, what = "w", c
        else:
            kind, _, what = c.partition("_")
            kind = {"u2": "u2", "ctrl": "ctrl", "qpos": "qpos"}.get(kind, kind)
            if c.startswith("u2_"):
                kind, what = "u2", c[3:]
        unit, meaning = _MEANINGS.get(kind, ("", c))
        out[c] = {"unit": unit, "meaning": f"{meaning}: {what}" if what else meaning}
    return out
