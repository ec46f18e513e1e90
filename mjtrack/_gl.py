"""Choose MuJoCo's offscreen GL backend before mujoco is first imported.

MuJoCo reads MUJOCO_GL once, at import. mjtrack renders headless, so it
defaults to EGL (Mesa renders on the CPU where there is no GPU) and falls back
to OSMesa when only that library is installed. A value the user set is kept.
"""

import ctypes.util
import os


def choose_backend() -> str | None:
    if "MUJOCO_GL" in os.environ:
        return os.environ["MUJOCO_GL"]
    for backend, lib in (("egl", "EGL"), ("osmesa", "OSMesa")):
        if ctypes.util.find_library(lib):
            os.environ["MUJOCO_GL"] = backend
            if backend == "osmesa":
                os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")
            return backend
    return None


BACKEND = choose_backend()
