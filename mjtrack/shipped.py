"""Where the shipped scenario and campaign files live (each overridable by an environment variable)."""

from __future__ import annotations

import os
from pathlib import Path

_ROOT = Path(__file__).resolve().parents[1]


def scenarios_dir() -> Path:
    """Shipped scenario files; override with MJTRACK_SCENARIOS."""
    return Path(os.environ.get("MJTRACK_SCENARIOS", _ROOT / "scenarios"))


def campaigns_dir() -> Path:
    """Shipped campaign files; override with MJTRACK_CAMPAIGNS."""
    return Path(os.environ.get("MJTRACK_CAMPAIGNS", _ROOT / "campaigns"))


def find(arg: str | Path, folder: Path | None = None) -> Path:
    """``arg`` as a file, or else the shipped ``<arg>.toml`` in ``folder`` (default: the scenarios)."""
    p = Path(arg)
    if p.suffix != ".toml" and not p.is_file():  # a directory of that name (a run's output) is not the file
        shipped = (folder or scenarios_dir()) / f"{arg}.toml"
        if shipped.is_file():
            return shipped
    return p
