"""Every number an input gives, checked once before it is used: the one place its type and range are judged.

A number reaches mjtrack from a TOML file (whose integers have no size limit in ``tomllib``), from
``--set``, from a Python caller's table (numpy scalars included) or from a compiled MJCF model. Each
goes through ``number`` (or ``whole``) here, and a matrix computed from them (a Jacobian, a gain)
through ``finite_array``, so a value Python or numpy cannot take as a finite double is a one-line
``ConfigError`` naming its key and the accepted values, never an OverflowError or a LinAlgError.

This module imports numpy only: ``mjtrack.inputs.tomlfile`` and the command line's ``list`` stay light.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..errors import ConfigError
from .nesting import MAX_DEPTH, too_deep
from .text import utf8

__all__ = ["finite_array", "is_number", "number", "plain", "shown", "whole"]

#: Largest whole number a count or a seed may be: TOML's own integers are 64-bit.
MAX_WHOLE = 2**63 - 1


def is_number(x) -> bool:
    """True for an int or a float of Python's or numpy's own, never a bool (True is not 1.0 here)."""
    return isinstance(x, (int, float, np.integer, np.floating)) and not isinstance(x, (bool, np.bool_))


def number(key: str, x, low: float | None = None, high: float | None = None, what: str = "a finite number") -> float:
    """``x`` as a float, or ConfigError naming ``key`` unless it is a finite number in [low, high].

    An integer too large for a double (a 400-digit one reads from TOML) is refused here, not left
    to raise OverflowError where it is first multiplied.
    """
    if not is_number(x):
        raise ConfigError(key, f"expected {what}, got {shown(x)}")
    try:
        value = float(x)
    except OverflowError:
        raise ConfigError(key, f"expected {what}, got an integer of {len(str(abs(int(x))))} digits "
                               "(more than a double holds)") from None
    if not math.isfinite(value):
        raise ConfigError(key, f"expected {what}, got {value!r}")
    if (low is not None and value < low) or (high is not None and value > high):
        raise ConfigError(key, f"expected {what} in [{low:g}, {high:g}], got {value!r}"
                          if low is not None and high is not None else f"expected {what}, got {value!r}")
    return value


def whole(key: str, x, low: int, high: int = MAX_WHOLE, what: str | None = None) -> int:
    """``x`` as an int, or ConfigError naming ``key`` and the accepted range unless low <= x <= high."""
    accepted = what or (f"a whole number >= {low}" if high == MAX_WHOLE else f"a whole number in [{low}, {high}]")
    if isinstance(x, (bool, np.bool_)) or not isinstance(x, (int, np.integer)):
        raise ConfigError(key, f"expected {accepted}, got {shown(x)}")
    if not low <= int(x) <= high:
        limit = " (TOML's integers are 64-bit)" if int(x) > high == MAX_WHOLE else ""
        raise ConfigError(key, f"expected {accepted}{limit}, got {shown(x)}")
    return int(x)


def finite_array(key: str, a, what: str) -> np.ndarray:
    """``a`` as a float array, or ConfigError naming ``key`` when any entry is NaN or infinite."""
    arr = np.asarray(a, dtype=float)
    if not np.isfinite(arr).all():
        bad = np.flatnonzero(~np.isfinite(arr.ravel()))
        where = f"entry {tuple(int(i) for i in np.unravel_index(bad[0], arr.shape))}" if arr.ndim else "it"
        raise ConfigError(key, f"{what} is not finite ({where} is {float(arr.ravel()[bad[0]])}); expected finite numbers")
    return arr


#: The compiled model's numbers a vehicle, its plant or its nominal model read: each must be finite. MuJoCo
#: compiles a NaN gear or ctrlrange without complaint, and the law's actuator map then holds NaN.
MODEL_FIELDS = ("body_mass", "body_inertia", "body_pos", "body_quat", "body_ipos", "body_iquat", "actuator_gear",
                "actuator_ctrlrange", "actuator_forcerange", "actuator_gainprm", "actuator_biasprm", "dof_damping",
                "dof_armature", "dof_frictionloss", "jnt_stiffness", "geom_size", "geom_pos", "geom_fluid", "site_pos",
                "site_quat", "qpos0", "numeric_data")
OPTION_FIELDS = ("timestep", "gravity", "wind", "density", "viscosity")


def model_numbers(mjmodel, path) -> None:
    """ConfigError naming ``vehicle`` unless every number of ``MODEL_FIELDS`` in the compiled MJCF is finite."""
    arrays = [(f, getattr(mjmodel, f)) for f in MODEL_FIELDS] + [(f"opt.{f}", getattr(mjmodel.opt, f))
                                                                  for f in OPTION_FIELDS]
    for field, values in arrays:
        arr = np.atleast_1d(np.asarray(values, dtype=float))
        if not np.isfinite(arr).all():
            row = np.argwhere(~np.isfinite(arr))[0]
            raise ConfigError("vehicle", f"{path}: the compiled MJCF's {field}{list(map(int, row))} is "
                                         f"{float(arr[tuple(row)])}; expected finite numbers")


def plain(value: Any, key: str) -> Any:
    """A table from a Python caller as TOML would give it: numpy scalars as int, float or bool, and every
    key a string (ConfigError naming ``key`` otherwise), copied through nested tables and lists.

    The one door of a caller's values (``Scenario(table)``, ``set=``): a value nested past ``MAX_DEPTH``, a
    TOML file's limit, or a list holding itself, is a ConfigError naming ``key``, never a RecursionError here
    or in a later walk (the checks, tomli_w, deepcopy)."""
    where = too_deep(value)
    if where is not None:  # named by its field: the top key below ``key`` (a caller's table names none)
        field = key if key or not isinstance(value, dict) else str(where[0])
        raise ConfigError(field or "scenario", f"nests lists or tables more than {MAX_DEPTH} deep (or holds "
                                               f"itself); mjtrack reads at most {MAX_DEPTH} levels, as a TOML file")
    return _plain(value, key)


def _plain(value: Any, key: str) -> Any:
    if isinstance(value, dict):
        out = {}
        for k, v in value.items():
            if not isinstance(k, str):
                raise ConfigError(key or "scenario", f"keys are strings, got {type(k).__name__} {k!r}")
            utf8(key or "scenario", k)
            out[k] = _plain(v, f"{key}.{k}" if key else k)
        return out
    if isinstance(value, (list, tuple)):
        return [_plain(v, f"{key}[{i}]") for i, v in enumerate(value)]
    if isinstance(value, str):
        return utf8(key or "scenario", value)
    if isinstance(value, np.bool_):
        return bool(value)
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.floating):
        return float(value)
    return value


def shown(x) -> str:
    """``x`` for a message: an enormous integer by its length, never its 400 digits on one line."""
    if isinstance(x, int) and not isinstance(x, bool) and abs(x) >= 10**30:
        return f"an integer of {len(str(abs(x)))} digits"
    text = repr(x)
    return text if len(text) <= 80 else f"{text[:77]}..."
