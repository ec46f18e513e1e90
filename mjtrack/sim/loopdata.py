"""The compiled loop's inputs by name: its settings, and the arrays one run keeps (``mjtrack.sim.loop``).

``mjtrack.sim.loop`` is a template, copied per vehicle into numba's cache, and numba keys its cache on
the types of a function's arguments; a named tuple's type is its class, so the class lives here, in
a module that any process can import (a class defined in a copy could not be found again).
"""

from __future__ import annotations

from collections import namedtuple

import numpy as np

#: The integer settings, in the order of ``cfg`` (``mjtrack.sim.loop``'s constants of the same names, upper case).
INT_SETTINGS = ("has_law", "layout", "clip", "control_every", "log_every", "frame_every", "n_steps", "error_at",
                "health_at", "rank_at", "v3_at", "noise", "delay_steps", "mocap", "dim", "engine", "external",
                "damping_at", "builtin", "b_at", "b_cols")
#: The float settings, in the order of ``cfgf``.
FLOAT_SETTINGS = ("dt", "max_position_error", "rank_tol", "blowup_factor", "marker_z")
#: The run's integer state, in the order of ``si``: the step reached, the status, rows and frames written.
INT_STATE = ("k", "status", "rows", "frames")
#: The run's float state, in the order of ``s``: the largest and the latest ||e||, V3(0), the peak of V3, the rank
#: test at t = 0, and when V3 first exceeded BLOWUP_FACTOR V3(0): (t, V3, rank / rank(0), saturated).
FLOAT_STATE = ("max_err", "err", "v3_0", "v3_peak", "rank0", "blow_t", "blow_v3", "blow_rank", "blow_sat")

#: What one run's loop reads and writes across its segments (``mjtrack.sim.loop.advance`` documents each).
LoopState = namedtuple("LoopState", (
    "cfg", "cfgf",                        # the settings, from ``settings``
    "C", "I",                             # the law's constants (``kernel.pack``)
    "A", "Ainv", "lo", "hi",              # the actuator map, its inverse, and the command limits
    "qpos", "qvel", "ctrl", "cmd",        # the plant's state and commands (MjData's own arrays on MuJoCo)
    "u", "info", "u_max",                 # the last inputs, the law's last internals, the largest |u| so far
    "m", "d", "warnings",                 # mjModel* and mjData* as integers, and MuJoCo's warning counters
    "sig",                                # the sensor noise's standard deviations
    "due", "cmds", "ring",                # the delay line
    "rows", "info_rows", "frames", "mocap_pos",  # what the run writes: the log, the law's rows, the frames
    "s", "si", "verdict",                 # the run's float and integer state and Theorem 1's
    "P", "X",                             # a compiled baseline's constants and state
))


def settings(**values) -> tuple[np.ndarray, np.ndarray]:
    """(cfg, cfgf): every one of ``INT_SETTINGS`` and ``FLOAT_SETTINGS``, by name, as the loop's two arrays.

    Raises
    ------
    TypeError
        If a setting is missing or unknown.
    """
    wrong = set(values) ^ set(INT_SETTINGS + FLOAT_SETTINGS)
    if wrong:
        raise TypeError(f"loop settings missing or unknown: {sorted(wrong)}")
    return (np.array([int(values[k]) for k in INT_SETTINGS], dtype=np.int64),
            np.array([float(values[k]) for k in FLOAT_SETTINGS], dtype=float))
