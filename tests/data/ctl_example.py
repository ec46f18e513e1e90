"""A user's controller, as a scenario names it: controller.type = "python", target = "ctl_example:Constant"."""

import os

import numpy as np


class Constant:
    """Holds u = [u1, u2] fixed; counts its resets and calls."""

    def __init__(self, u1=0.0, u2=0.0):
        self.u = np.array([u1, u2], dtype=float)
        self.resets = self.calls = 0

    def reset(self):
        self.resets += 1

    def compute(self, t, p, R, v, w, ref, model):
        self.calls += 1
        return self.u


class NoCompute:
    def reset(self):
        pass


class Raises(Constant):
    def compute(self, t, p, R, v, w, ref, model):
        raise ValueError("the user's bug")


class Marker(Constant):
    """Constant, and says ``marker`` on its stderr at its first ``compute``: the run is then in its loop (a
    file would not do: what a controller writes in a temporary directory stays in its own, private one)."""

    def __init__(self, marker, u1=0.0, u2=0.0):
        super().__init__(u1, u2)
        self.marker = marker

    def compute(self, t, p, R, v, w, ref, model):
        if self.calls == 0:
            os.write(2, f"{self.marker}\n".encode())
        return super().compute(t, p, R, v, w, ref, model)


class Cheat(Constant):
    """Writes p into the reference and the state it is handed: neither may reach the runner's own."""

    def compute(self, t, p, R, v, w, ref, model):
        ref[0] = p
        p[:] = 0.0
        return super().compute(t, p, R, v, w, ref, model)


class RaisesLater(Constant):
    """Fails at its 501st call (t = 0.5 s at 1 kHz) with the exception ``kind`` names."""

    def __init__(self, kind="ValueError", **kw):
        super().__init__(**kw)
        self.kind = kind

    def compute(self, t, p, R, v, w, ref, model):
        if self.calls == 500:
            if self.kind == "SystemExit":
                raise SystemExit(0)
            if self.kind == "KeyboardInterrupt":
                raise KeyboardInterrupt
            raise ValueError("the user's bug,\nover two lines")
        return super().compute(t, p, R, v, w, ref, model)


class Words(Constant):
    def compute(self, t, p, R, v, w, ref, model):
        return ["thrust", "torque"]


class BadInit(Constant):
    def __init__(self):
        raise RuntimeError("no licence")


class BadReset(Constant):
    def reset(self):
        raise KeyError("state")


class BadCheck(Constant):
    def check(self, model):
        raise TypeError("cannot read the model")


class Sleeper(Marker):
    """Marker, then blocks in ``compute`` for a minute: only a signal raised at once stops it."""

    def compute(self, t, p, R, v, w, ref, model):
        out = super().compute(t, p, R, v, w, ref, model)
        import time

        time.sleep(60)
        return out


def not_a_class(command="true"):
    import os

    os.system(command)


class Blocks(Constant):
    """Blocks in its first ``compute`` for ten minutes, and says nothing."""

    def compute(self, t, p, R, v, w, ref, model):
        import time

        time.sleep(600)
        return super().compute(t, p, R, v, w, ref, model)


class Crashes(Constant):
    """Crashes its process at its 501st call (t = 0.5 s at 1 kHz): ``kind`` "segfault" reads address 0,
    "exit" calls os._exit(7), "hang" blocks every signal and sleeps in C."""

    def __init__(self, kind="segfault", **kw):
        super().__init__(**kw)
        self.kind = kind

    def compute(self, t, p, R, v, w, ref, model):
        if self.calls == 500:
            import ctypes
            import os
            import signal
            import time

            if self.kind == "segfault":
                ctypes.string_at(0)
            elif self.kind == "exit":
                os._exit(7)
            else:
                signal.pthread_sigmask(signal.SIG_BLOCK, set(signal.Signals) - {signal.SIGKILL, signal.SIGSTOP})
                time.sleep(600)
        return super().compute(t, p, R, v, w, ref, model)


class ZeroesModel(Constant):
    """Zeroes the actuator map of the model it is handed: the runner's own A, limits and metrics must not see it."""

    def compute(self, t, p, R, v, w, ref, model):
        model.actuators.A[:] = 0.0
        model.M = 0.0
        return super().compute(t, p, R, v, w, ref, model)


class CheatsCompiled(Constant):
    """A compiled step (``ctl_compiled_cheat``) that writes p into the reference it is handed."""

    def kernel(self, model, ref0):
        return "ctl_compiled_cheat", np.zeros(1), np.zeros(1)


class Stubborn(Constant):
    """Masks every signal and sleeps in its constructor: only a process apart from mjtrack's can be stopped."""

    def __init__(self, **kw):
        import signal
        import time

        signal.pthread_sigmask(signal.SIG_BLOCK, set(signal.Signals))
        for s in (signal.SIGINT, signal.SIGTERM):
            signal.signal(s, signal.SIG_IGN)
        time.sleep(1000)


class AnswersInf(Constant):
    """Answers an infinite surge force after t = 0.05 s, as ``ctl_compiled:Infinite``'s step does."""

    def compute(self, t, p, R, v, w, ref, model):
        return np.array([np.inf, 0.0]) if t > 0.05 else np.zeros(2)


class SaysItsCache(Constant):
    """At ``reset`` (in its run's child), writes the file ``token`` into its numba cache directory and says
    that directory on its stderr."""

    def __init__(self, token="", **kw):
        super().__init__(**kw)
        self.token = token

    def reset(self):
        super().reset()
        where = os.environ.get("NUMBA_CACHE_DIR", "")
        if self.token and where:
            with open(os.path.join(where, self.token), "w") as f:
                f.write("kept")
        os.write(2, f"ctl_example cache: {where}\n".encode())
