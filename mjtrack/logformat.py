"""The columns of log.csv: what the runner writes and what the scenario's size check counts."""

from __future__ import annotations


def log_columns(dim: int, actuator_names: tuple[str, ...], nq: int, n_u2: int) -> list[str]:
    """Column names of log.csv for an n-dimensional vehicle with ``n_u2`` torques."""
    axes = "xyz"[:dim]
    vel = ("u", "v", "w")[:dim]
    rates = ("r",) if dim == 2 else ("p", "q", "r")
    attitude = ("yaw",) if dim == 2 else ("roll", "pitch", "yaw")
    return (["t", *axes, *attitude, *(f"{a}_d" for a in axes), *(f"{a}dot_d" for a in axes),
             *(f"e_{a}" for a in axes), *vel, *rates, "u1", *(f"u2_{i}" for i in range(n_u2)),
             *(f"ctrl_{n}" for n in actuator_names), "V3", "V3_dot", "sigma_min_B"]
            + [f"qpos_{i}" for i in range(nq)])
