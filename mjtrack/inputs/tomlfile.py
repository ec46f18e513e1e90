"""Reading a TOML input file, every failure one line under the caller's key.

Kept apart from ``mjtrack.inputs.scenario`` so that ``mjtrack list``, which reads names and descriptions only,
imports neither numpy, MuJoCo nor numba.
"""

from __future__ import annotations

import tomllib
from pathlib import Path

from ..errors import ConfigError


def read_toml(path: Path, key: str) -> tuple[dict, str]:
    """(parsed table, text) of a TOML file; every failure a one-line ConfigError under ``key``."""
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise ConfigError(key, f"cannot read {path}: {exc.strerror or exc}") from None
    return parse_toml(raw, path, key)


def parse_toml(raw: bytes, path: Path, key: str) -> tuple[dict, str]:
    """(parsed table, text) of the bytes ``raw`` read from ``path`` (named in messages); as ``read_toml``."""
    try:
        # utf-8-sig: a byte-order mark, which some editors write, is valid UTF-8 and not part of the TOML.
        text = raw.decode("utf-8-sig")
        return tomllib.loads(text), text
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(key, f"{path} is not valid TOML: {exc}") from None
    except UnicodeDecodeError:
        raise ConfigError(key, f"{path} is not a UTF-8 text file") from None


def description(path: Path, key: str) -> str:
    """A scenario, campaign, falsification or margins file's ``description``, read and never built; a
    falsification's marked ``[falsify]``, a margins search's ``[margins]``."""
    raw = read_toml(path, key)[0]
    desc = raw.get("description", "")
    if not isinstance(desc, str):
        raise ConfigError("description", f"expected a string, got {type(desc).__name__}")
    for table in ("falsify", "margins"):
        if table in raw:
            return f"[{table}] {desc}"
    return desc
