"""A user's controller, as a scenario names it: controller.type = "python", target = "ctl_example:Constant"."""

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
    """Constant, and touches the file ``marker`` at its first ``compute``: the run is then in its loop."""

    def __init__(self, marker, u1=0.0, u2=0.0):
        super().__init__(u1, u2)
        self.marker = marker

    def compute(self, t, p, R, v, w, ref, model):
        if self.calls == 0:
            open(self.marker, "w").close()
        return super().compute(t, p, R, v, w, ref, model)
