"""MuJoCo's warnings, caught: never printed, never appended to MUJOCO_LOG.TXT in the working directory.

MuJoCo's warning handler is process-global, so each text goes to the list of whoever last claimed
it (``SINK``): two plants in one process (a vector of environments) each judge their own, and a
model being compiled collects its own. Texts raised before anyone claimed the handler land in
``WARNINGS``. Without a handler MuJoCo prints the text and appends it to MUJOCO_LOG.TXT in the
working directory (a 2 GB include did, on an exit-2 path).
"""

from __future__ import annotations

from contextlib import contextmanager

import mujoco

WARNINGS: list[str] = []
SINK = {"to": WARNINGS}


def _on_warning(text: str) -> None:
    SINK["to"].append(text)


def install() -> None:
    """Route MuJoCo's warnings into ``SINK`` (idempotent)."""
    if mujoco.get_mju_user_warning() is not _on_warning:
        mujoco.set_mju_user_warning(_on_warning)


@contextmanager
def collected():
    """Within the block, MuJoCo's warnings go to the list this yields (compiling a model)."""
    install()
    mine: list[str] = []
    saved, SINK["to"] = SINK["to"], mine
    try:
        yield mine
    finally:
        SINK["to"] = saved
