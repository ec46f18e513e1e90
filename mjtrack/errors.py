"""Errors a user can fix: each prints as one line, and the CLI exits with code 2."""


class MjtrackError(Exception):
    """Base class for every user-facing mjtrack error."""


class ConfigError(MjtrackError, ValueError):
    """A scenario or command-line value is malformed; the message names the key.

    Parameters
    ----------
    key : str
        Dotted key path, for example ``"controller.ke"``.
    message : str
        What is wrong and which values are accepted.
    """

    def __init__(self, key: str, message: str):
        self.key, self.message = key, message
        super().__init__(f"{key}: {message}" if key else message)


class RankError(MjtrackError):
    """Assumption 2 fails: the matrix B of eq. (3) lost rank for the chosen delta."""
