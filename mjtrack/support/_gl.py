"""Choose MuJoCo's offscreen GL backend before mujoco is first imported.

MuJoCo reads MUJOCO_GL once, at import, and refuses to import at all with a
value it does not know. mjtrack renders headless, so it defaults to EGL (Mesa
renders on the CPU where there is no GPU) and falls back to OSMesa when only
that library is installed. A valid value the user set is kept. An invalid one
is remembered in ``INVALID`` and replaced by "disable", so the commands that do
not render still work; rendering then fails with one line naming the variable.
"""

import ctypes
import os
import platform

#: Library names tried, in order, for each headless backend (a dlopen is faster than find_library,
#: which runs ldconfig in a subprocess, and start-up time matters: see mjtrack.support._signals).
_LIBS = {"egl": ("libEGL.so.1", "libEGL.so"), "osmesa": ("libOSMesa.so.8", "libOSMesa.so.6", "libOSMesa.so")}


def _loadable(names) -> bool:
    for name in names:
        try:
            ctypes.CDLL(name)
            return True
        except OSError:
            pass
    return False

#: Values MuJoCo 4.2's gl_context accepts (mujoco.rendering.classic.gl_context) on this system ('' is its default).
VALID = ("egl", "osmesa", "glfw", "glx") if platform.system() == "Linux" else \
    ("glfw", "cgl") if platform.system() == "Darwin" else ("glfw", "wgl")
_ALSO_VALID = ("enable", "enabled", "on", "true", "1", "", "disable", "disabled", "off", "false", "0")

INVALID: str | None = None
"""The user's MUJOCO_GL when MuJoCo would not accept it, else None."""


def choose_backend() -> str | None:
    global INVALID
    if "MUJOCO_GL" in os.environ:
        value = os.environ["MUJOCO_GL"]
        if value.lower().strip() not in VALID + _ALSO_VALID:
            INVALID = value
            os.environ["MUJOCO_GL"] = "disable"
        return os.environ["MUJOCO_GL"]
    for backend, libs in _LIBS.items():
        if _loadable(libs):
            os.environ["MUJOCO_GL"] = backend
            if backend == "osmesa":
                os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")
            return backend
    return None


def invalid_message() -> str | None:
    """The one-line complaint about an invalid MUJOCO_GL, or None."""
    if INVALID is None:
        return None
    return f"MUJOCO_GL={INVALID!r} is not a backend MuJoCo knows; expected one of {', '.join(VALID)} (egl or " \
           "osmesa render headless on the CPU)"


BACKEND = choose_backend()
