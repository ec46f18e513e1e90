"""Every path a user gives, looked up once here: a path no filesystem takes is a one-line ConfigError.

Free of numpy, as ``mjtrack list`` and the output directories' checks (``mjtrack.outputs.rundir``) must be.
"""

from __future__ import annotations

import errno
import os
import stat

from ..errors import ConfigError

__all__ = ["is_dir", "is_file", "path_stat"]


def path_stat(key: str, path, follow: bool = True) -> os.stat_result | None:
    """The stat of a user-given ``path`` (``os.lstat`` unless ``follow``), None when nothing is there: the one
    look-up every input path (a scenario, a campaign, a vehicle, a directory to report on) goes through.

    ``Path.is_file`` raises for a name past NAME_MAX or a path past PATH_MAX (ENAMETOOLONG), and for EACCES,
    and says False for a NUL byte or a loop of links, which then reads as "no such file"; here each is
    a one-line ConfigError naming ``key`` and saying why the filesystem could not look the path up.

    Parameters
    ----------
    key : str
        The argument or scenario key the path came from, named in the error.
    path : str or os.PathLike
        The path as given.
    follow : bool
        Follow a final symbolic link (``os.stat``), or stat the link itself (``os.lstat``).

    Returns
    -------
    os.stat_result or None
        None if no file of that name exists (ENOENT).

    Raises
    ------
    ConfigError
        For any other failure of the look-up: a NUL byte, ENAMETOOLONG, ELOOP, ENOTDIR, EACCES, ...
    """
    name = repr(os.fspath(path))
    name = name if len(name) <= 80 else f"{name[:77]}..."  # a 4000-byte path is not one to show whole
    try:
        return os.stat(path) if follow else os.lstat(path)
    except FileNotFoundError:
        return None
    except ValueError:  # "embedded null byte": no filesystem takes the name
        raise ConfigError(key, f"{name} holds a NUL byte; expected a path the filesystem can look up") from None
    except OSError as exc:
        why = {errno.ENAMETOOLONG: f"a name longer than the filesystem's limit, or a path over PATH_MAX "
                                   f"({len(os.fsencode(path))} bytes)",
               errno.ELOOP: "a loop of symbolic links", errno.ENOTDIR: "a component of it is not a directory",
               }.get(exc.errno, exc.strerror or type(exc).__name__)
        raise ConfigError(key, f"cannot look up {name}: {why}; expected a path the filesystem can look up") from None


def is_file(key: str, path) -> bool:
    """True if ``path`` is a regular file (or a link to one); ConfigError naming ``key`` as ``path_stat``."""
    st = path_stat(key, path)
    return st is not None and stat.S_ISREG(st.st_mode)


def is_dir(key: str, path) -> bool:
    """True if ``path`` is a directory (or a link to one); ConfigError naming ``key`` as ``path_stat``."""
    st = path_stat(key, path)
    return st is not None and stat.S_ISDIR(st.st_mode)
