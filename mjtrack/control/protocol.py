"""The controller protocol: what the runner calls, at the control rate, for a controller other than the paper's law.

A controller is any object with

    reset()                                      at the start of each run
    compute(t, p, R, v, w, ref, model) -> u      the generalised inputs [u1, u2] of (2)

and, optionally, ``check(model)``, called once when the scenario is built, which raises
``ConfigError`` for a vehicle the controller cannot serve.

``p, R, v, w`` are what the controller reads (after any sensor noise): position, rotation, body
velocity and angular velocity, as in (1). ``ref`` is p_d and its first three derivatives at t (4 x n),
``model`` the vehicle's nominal model (``mjtrack.vehicles.base.VehicleModel``). The runner turns u
into actuator commands through the vehicle's actuator map, clips them to the actuators' limits, and
logs the u the actuators deliver, exactly as for the paper's law, whose compiled fast path
(``mjtrack.sim.loop``) it keeps. The shipped baselines keep one too: their ``kernel(model, ref0)`` gives
the compiled law the loop calls in place of Python (``mjtrack.control.compiled``, ``kernel`` here),
and a user's controller may offer its own numba-compiled step the same way (``kernel`` says how;
``docs/controllers.md`` has an example).

Scenarios name a controller by ``controller.type``: ``"python"`` with ``controller.target =
"package.module:ClassName"``, or one of the baselines shipped here (``BUILTIN``). The table
``[controller.params]`` is passed to the class's constructor as keyword arguments. A ``"python"``
controller's runs go on in a child process (``mjtrack.control.isolate``) unless ``controller.isolation
= "none"``: its crash ends the run with status ``error``, not mjtrack.
"""

from __future__ import annotations

import importlib
import inspect
import sys

import numbers

import numpy as np

from ..support import _signals
from ..errors import ConfigError, ControllerFailure

#: Baselines shipped with mjtrack, by ``controller.type``, each with its published source in its docstring.
BUILTIN = {"lookahead": "mjtrack.control.lookahead:LookAhead",
           "geometric-se3": "mjtrack.control.geometric:GeometricSE3",
           "los-pid": "mjtrack.control.los:LosPid"}


#: target -> the closure its first in-process build imported (``controller.isolation = "none"``).
_CLOSURES: dict[str, list[str]] = {}

#: The ``[controller]`` keys every controller shares: the control rate and the nominal model's mismatch.
SHARED_KEYS = ("rate", "model")


def switched(table: dict, name: str) -> dict:
    """The ``[controller]`` table that runs the shipped baseline ``name`` in place of ``table``'s own
    controller: the baseline's published defaults, with ``table``'s shared keys (``SHARED_KEYS``), so
    that every controller samples as often and knows the vehicle as well. ``table`` itself if
    ``name`` is its own type. ConfigError naming ``controller.type`` for a name that is neither."""
    own = table["type"]
    if name == own:
        return table
    if name not in BUILTIN:
        why = (" (the paper's law needs the scenario's own gains: start from one of its scenarios)"
               if name == "aguiar-hespanha" else "")
        raise ConfigError("controller.type", f"expected {own!r} (the scenario's own) or a built-in baseline "
                                             f"({', '.join(BUILTIN)}), got {name!r}{why}")
    return {"type": name, **{k: table[k] for k in SHARED_KEYS if k in table}}


class Controller:
    """A base class for controllers (subclassing it is optional: the protocol is the two methods)."""

    def reset(self) -> None:
        """Called at the start of each run."""

    def compute(self, t: float, p: np.ndarray, R: np.ndarray, v: np.ndarray, w: np.ndarray, ref: np.ndarray,
                model) -> np.ndarray:
        """The generalised inputs [u1, u2] at time t (see the module's notes)."""
        raise NotImplementedError


class OpenLoop(Controller):
    """Constant actuator commands, as the protocol's inputs u = A c (``controller.type = "open-loop"``,
    which the runner runs without calling Python at all)."""

    def __init__(self, commands):
        self.commands = np.asarray(commands, dtype=float)

    def compute(self, t, p, R, v, w, ref, model):
        return model.actuators.inputs(self.commands)


def attribute(obj, name: str):
    """``getattr(obj, name, None)``, None also where the object's own ``__getattr__`` raises (SystemExit
    included): mjtrack asks a controller what it offers, and a raise is no offer."""
    try:
        return getattr(obj, name, None)
    except BaseException as exc:
        if _signals.interrupting(exc) is not None and _signals.delivered_during(exc):
            raise
        return None


def satisfies(obj) -> bool:
    """True when ``obj`` (a class or an instance) has ``reset()`` and ``compute(t, p, R, v, w, ref, model)``.

    A class is judged before anything of it runs: its ``compute`` must bind the seven arguments after
    ``self`` (or, a static method, without it), so a class that is not a controller (``subprocess:Popen``,
    ``io:FileIO``) is refused unconstructed, before its constructor can touch a file.
    """
    reset, compute = attribute(obj, "reset"), attribute(obj, "compute")
    if not (callable(reset) and callable(compute)):
        return False
    args = (0.0, None, None, None, None, None, None)
    if inspect.isclass(obj) and not isinstance(inspect.getattr_static(obj, "compute", None), staticmethod):
        args = (None, *args)  # the unbound method's self
    try:
        inspect.signature(compute).bind(*args)
    except (TypeError, ValueError):
        return False
    return True


PROTOCOL = ("does not satisfy the controller protocol: it needs reset() and compute(t, p, R, v, w, ref, model) "
            "(mjtrack.control.protocol)")


def load(target: str, params: dict, key: str = "controller.target"):
    """Import ``"package.module:ClassName"`` and build it with ``params``; ConfigError naming ``key`` otherwise."""
    module_name, sep, class_name = target.partition(":")
    # every part a name: a relative ".mod" has no package to be relative to (import_module's TypeError)
    if not sep or not all(part.isidentifier() for part in module_name.split(".")) or not class_name.isidentifier():
        raise ConfigError(key, f'expected "package.module:ClassName", got {target!r}')
    try:
        with _signals.user_code():
            module = importlib.import_module(module_name)
    except ImportError as exc:
        raise ConfigError(key, f"cannot import the module {module_name!r}: {exc}") from None
    except BaseException as exc:  # the module itself raised (a SyntaxError, its own checks) while importing
        if _signals.interrupting(exc) is not None and _signals.delivered_during(exc):
            raise
        raise ConfigError(key, f"importing the module {module_name!r} raised {type(exc).__name__}: "
                               f"{line(exc)}") from None
    cls = getattr(module, class_name, None)
    if cls is None:
        raise ConfigError(key, f"the module {module_name!r} has no {class_name!r}")
    if not inspect.isclass(cls):  # a function (os:system, say) would run with the user's parameters
        raise ConfigError(key, f"{target} is not a class (a {type(cls).__name__}); name a controller class")
    if not satisfies(cls):
        raise ConfigError(key, f"{target} {PROTOCOL}")
    try:
        with _signals.user_code():
            obj = cls(**params)
    except ConfigError:
        raise  # it names its own key (controller.params.NAME)
    except (TypeError, ValueError) as exc:
        raise ConfigError("controller.params", f"{target} refused its parameters: {line(exc)}") from None
    except BaseException as exc:
        if _signals.interrupting(exc) is not None and _signals.delivered_during(exc):
            raise
        raise ConfigError(key, f"{target} raised {type(exc).__name__} when built: {line(exc)}") from None
    if not satisfies(obj):  # an instance can still lose them (a __getattr__, a compute set to None)
        raise ConfigError(key, f"{target} {PROTOCOL}")
    return obj


def from_config(kind: str, ctl: dict, model, ref0) -> tuple[object, list[str]]:
    """(controller, files): the controller a scenario's ``[controller]`` table names (``kind`` is
    ``"python"`` or a key of ``BUILTIN``), checked against the vehicle's nominal ``model`` if it has
    ``check``, and the files of a user's controller's closure (``mjtrack.control.closure.closure``),
    the module its ``kernel(model, ref0)`` names included (``ref0``: p_d's first row).

    A ``"python"`` controller isolated in a process (the default) is imported, built and checked in a
    child (``mjtrack.control.isolate.probe``): what comes back is an ``Isolated``, not its object.
    """
    from .closure import closure
    from .isolate import probe

    params = ctl.get("params", {})
    if kind == "python":
        if "target" not in ctl:
            raise ConfigError("controller.target", 'required for type "python": "package.module:ClassName"')
        if ctl.get("isolation", "process") == "process":  # untrusted: none of its code runs in this process
            isolated = probe(ctl["target"], params, model, ref0)
            return isolated, isolated.files
        module = ctl["target"].partition(":")[0]
        before = set(sys.modules) - {module}  # its own file, even where this process imported it before
        controller = load(ctl["target"], params)
        check(controller, kind, model)
        kernel(controller, model, ref0)  # its compiled step's module decides the numbers too
        # the first build in this process imports the closure; later ones find it imported already
        return controller, _CLOSURES.setdefault(ctl["target"], closure(before))
    else:
        if "target" in ctl:
            raise ConfigError("controller.target", 'applies to type "python" only')
        controller, files = load(BUILTIN[kind], params, key="controller.type"), []
    check(controller, kind, model)
    return controller, files


def check(controller, kind: str, model) -> None:
    """``controller.check(model)`` where it has one; ConfigError naming the scenario's key if it fails."""
    if callable(attribute(controller, "check")):
        try:
            controller.check(model)
        except ConfigError:
            raise
        except BaseException as exc:
            if _signals.interrupting(exc) is not None and _signals.delivered_during(exc):
                raise
            raise ConfigError("controller.type" if kind != "python" else "controller.target",
                              f"{type(controller).__name__}.check raised {type(exc).__name__}: {line(exc)}") from None


def line(exc: BaseException) -> str:
    """An exception's text on one printable line."""
    return printable(str(exc)) or type(exc).__name__


def printable(text: str) -> str:
    """``text`` on one line, each character a terminal only prints: an escape sequence in a controller's
    error could otherwise rewrite the line mjtrack prints ("ok" over "error") (``support.text.one_line``)."""
    from ..support.text import one_line

    return one_line(text)


def reset(controller) -> None:
    """``controller.reset()`` at the start of a run; ConfigError naming ``controller.target`` if it fails
    (nothing has been simulated yet)."""
    try:
        with _signals.user_code():
            controller.reset()
    except BaseException as exc:
        if _signals.interrupting(exc) is not None and _signals.delivered_during(exc):
            raise
        raise ConfigError("controller.target", f"{type(controller).__name__}.reset raised "
                                               f"{type(exc).__name__}: {line(exc)}") from None


def kernel(controller, model, ref0) -> tuple[int, np.ndarray, np.ndarray, str | None]:
    """(kind, P, X, module) of a controller the compiled loop evaluates itself, from its optional
    ``kernel(model, ref0)``; (0, empty, empty, None) for one Python evaluates at every control step.

    A shipped baseline's ``kernel`` gives its kind in ``mjtrack.control.compiled`` (module None). A
    user's gives ``(module, P, X)``: the name of a module whose numba-compiled ``step(kind, P, X, t,
    ref, p, R, v, w) -> u`` the loop is compiled with (kind 1), its constants ``P`` and its state
    ``X``, two 1-D float arrays that the loop passes to every call (``X`` persists between them).
    The loop then never calls Python for it; an isolated controller's loop runs in its child process.

    Raises
    ------
    ConfigError
        Naming ``controller.target``, for a user's ``kernel`` that raises or gives anything else.
    """
    if not callable(attribute(controller, "kernel")):
        return 0, np.zeros(0), np.zeros(0), None
    if type(controller).__module__ in {target.partition(":")[0] for target in BUILTIN.values()}:
        kind, P, X = controller.kernel(model, ref0)
        return int(kind), np.ascontiguousarray(P, dtype=float), X, None
    name = type(controller).__name__
    try:
        module, P, X = controller.kernel(model, ref0)
        step = getattr(importlib.import_module(module), "step", None)
    except BaseException as exc:
        if _signals.interrupting(exc) is not None and _signals.delivered_during(exc):
            raise
        raise ConfigError("controller.target", f"{name}.kernel raised {type(exc).__name__}: {line(exc)} (it "
                                               "returns (module, P, X): mjtrack.control.protocol.kernel)") from None
    if not callable(getattr(step, "py_func", None)):
        raise ConfigError("controller.target", f"{name}.kernel names the module {module!r}, which has no numba-"
                                               "compiled step(kind, P, X, t, ref, p, R, v, w)")
    for label, a in (("P", P), ("X", X)):
        if not (isinstance(a, np.ndarray) and a.dtype == np.float64 and a.ndim == 1 and a.flags.c_contiguous
                and a.flags.writeable):
            raise ConfigError("controller.target", f"{name}.kernel's {label} must be a writeable 1-D float64 "
                                                   f"numpy array, got {type(a).__name__} {getattr(a, 'dtype', '')}")
    return 1, P, X, module


def evaluate(controller, t, state, ref, model, n_inputs: int) -> np.ndarray:
    """``controller.compute`` at one control step, its answer checked: a float vector of ``n_inputs``.

    The controller gets copies of the state and of the reference, so nothing it writes reaches the
    runner's own (the metrics are computed from those). A signal is raised at once while it computes
    (a blocking controller can be stopped); anything the controller itself raises, SystemExit and
    KeyboardInterrupt included, is a ``ControllerFailure`` naming it.

    Raises
    ------
    ControllerFailure
        The controller raised, or returned something other than ``n_inputs`` finite-or-not floats.
    """
    name = type(controller).__name__
    args = (state.p.copy(), state.R.copy(), state.v.copy(), state.w.copy(), np.array(ref, dtype=float))
    try:
        with _signals.immediate(), _signals.user_code():
            u = controller.compute(t, *args, model)
    except BaseException as exc:
        if isinstance(exc, _signals.Deadline) or (_signals.interrupting(exc) is not None
                                                   and _signals.delivered_during(exc)):
            raise  # a real signal or the wall-time limit, not the controller's own raise
        raise ControllerFailure(f"the controller {name} raised {type(exc).__name__} at t = {t:.3f} s: "
                                f"{line(exc)}") from None
    try:
        given = np.asarray(u)
        # pass 21: complex lost its imaginary part, and text was parsed as numbers; Python's own numbers (an int
        # past int64's range) are an object array, each a real number or not
        real = given.dtype.kind in "iuf" or (given.dtype.kind == "O" and all(
            isinstance(x, numbers.Real) and not isinstance(x, (bool, np.bool_)) for x in given.ravel()))
        if not real:
            raise TypeError(f"its entries are {given.dtype}, not real numbers")
        u = given.astype(float)
    except BaseException as exc:  # its __float__ or __array__ raising SystemExit, a huge int's OverflowError
        if _signals.interrupting(exc) is not None and _signals.delivered_during(exc):
            raise
        raise ControllerFailure(f"the controller {name} returned {type(u).__name__} at t = {t:.3f} s, not "
                                f"numbers: {type(exc).__name__}: {line(exc)}") from None
    if u.shape != (n_inputs,):
        raise ControllerFailure(f"the controller {name} returned {np.shape(u)} inputs at t = {t:.3f} s; "
                                f"expected [u1, u2] with {n_inputs} entries")
    return u
