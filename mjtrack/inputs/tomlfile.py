"""Reading a TOML input file, every failure one line under the caller's key.

Kept apart from ``mjtrack.inputs.scenario`` so that ``mjtrack list``, which reads names and descriptions only,
imports neither numpy, MuJoCo nor numba.
"""

from __future__ import annotations

import os
import tomllib
from pathlib import Path

from ..errors import ConfigError
from ..support.nesting import MAX_DEPTH, too_deep

__all__ = ["MAX_BYTES", "MAX_DEPTH", "description", "loads", "parse_toml", "read_toml"]


def loads(text: str, key: str, where: str) -> dict:
    """``tomllib.loads(text)``, the one place mjtrack parses TOML: a nesting past ``MAX_DEPTH`` is a one-line
    ConfigError under ``key`` naming ``where``; ``tomllib.TOMLDecodeError`` is the caller's to say."""
    try:
        value = tomllib.loads(text)
    except RecursionError:
        value = None
    if value is None or too_deep(value) is not None:
        raise ConfigError(key, f"{where} nests arrays or tables more than {MAX_DEPTH} deep; mjtrack reads at most "
                               f"{MAX_DEPTH} levels")
    return value


#: The largest input TOML file read (4 MiB): the shipped scenarios and campaigns are a few kB; a file past it
#: is refused before it is read (a sparse file of many GiB would otherwise be read whole, twice its size in memory).
MAX_BYTES = 4 << 20


def read_toml(path: Path, key: str) -> tuple[dict, str]:
    """(parsed table, text) of a TOML file; every failure a one-line ConfigError under ``key``, a file of more
    than ``MAX_BYTES`` one (its size taken by fstat on the opened descriptor, and at most one byte more read)."""
    try:
        with open(path, "rb") as f:
            size = os.fstat(f.fileno()).st_size
            raw = f.read(MAX_BYTES + 1) if size <= MAX_BYTES else b""
    except OSError as exc:
        raise ConfigError(key, f"cannot read {path}: {exc.strerror or exc}") from None
    if size > MAX_BYTES or len(raw) > MAX_BYTES:
        raise ConfigError(key, f"{path} is {max(size, len(raw))} bytes; mjtrack reads an input file of at most "
                               f"{MAX_BYTES} bytes ({MAX_BYTES >> 20} MiB)")
    return parse_toml(raw, path, key)


def parse_toml(raw: bytes, path: Path, key: str) -> tuple[dict, str]:
    """(parsed table, text) of the bytes ``raw`` read from ``path`` (named in messages); as ``read_toml``."""
    try:
        # utf-8-sig: a byte-order mark, which some editors write, is valid UTF-8 and not part of the TOML.
        text = raw.decode("utf-8-sig")
        return loads(text, key, str(path)), text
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
