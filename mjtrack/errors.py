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

    def __reduce__(self):  # it crosses from an isolated run's child process (mjtrack.control.isolate)
        return type(self), (self.key, self.message)


class RankError(MjtrackError):
    """Assumption 2 fails: the matrix B of eq. (3) lost rank for the chosen delta."""


class ControllerFailure(MjtrackError):
    """A user's controller failed mid-run (raised, or returned what is not [u1, u2]).

    The runner ends the run with status ``error`` and this one-line message, keeping what was
    simulated up to it; it is never a bad input (exit 2), since the run had started.
    """
