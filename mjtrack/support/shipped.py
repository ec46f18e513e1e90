"""Where the shipped models, scenarios and campaigns live (each overridable by an environment variable).

In a checkout (and an editable install) they are the top-level ``models/``, ``scenarios/`` and
``campaigns/`` beside the package. A wheel carries them as package data, ``mjtrack/_shipped/<name>/``,
copied there by ``setup.py``'s build step, so an installed mjtrack finds them without the checkout.
"""

from __future__ import annotations

import os
from pathlib import Path

_PACKAGE = Path(__file__).resolve().parents[1]  # mjtrack/, this module being in mjtrack/support/
#: The directory inside an installed package that holds the shipped files (``setup.py`` writes it).
SHIPPED = "_shipped"


def _shipped(name: str) -> Path:
    inside = _PACKAGE / SHIPPED / name
    return inside if inside.is_dir() else _PACKAGE.parent / name


def models_dir() -> Path:
    """Shipped MJCF files; override with MJTRACK_MODELS."""
    return Path(os.environ.get("MJTRACK_MODELS", _shipped("models")))


def scenarios_dir() -> Path:
    """Shipped scenario files; override with MJTRACK_SCENARIOS."""
    return Path(os.environ.get("MJTRACK_SCENARIOS", _shipped("scenarios")))


def campaigns_dir() -> Path:
    """Shipped campaign files; override with MJTRACK_CAMPAIGNS."""
    return Path(os.environ.get("MJTRACK_CAMPAIGNS", _shipped("campaigns")))


def find(arg: str | Path, folder: Path | None = None, key: str = "scenario") -> Path:
    """``arg`` as a file, or else the shipped ``<arg>.toml`` in ``folder`` (default: the scenarios); a path
    the filesystem cannot look up (too long, a NUL byte, a loop of links) is a ConfigError naming ``key``."""
    from .paths import is_file

    p = Path(arg)
    # a directory of that name (a run's output) is not the file
    if p.suffix != ".toml" and not is_file(key, p):
        shipped = (folder or scenarios_dir()) / f"{arg}.toml"
        if is_file(key, shipped):
            return shipped
    return p
