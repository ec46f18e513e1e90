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


def find(arg: str | Path, folder: Path | None = None) -> Path:
    """``arg`` as a file, or else the shipped ``<arg>.toml`` in ``folder`` (default: the scenarios)."""
    p = Path(arg)
    if p.suffix != ".toml" and not p.is_file():  # a directory of that name (a run's output) is not the file
        shipped = (folder or scenarios_dir()) / f"{arg}.toml"
        if shipped.is_file():
            return shipped
    return p
