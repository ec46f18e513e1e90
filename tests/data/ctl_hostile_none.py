"""Controllers that misbehave in ways only a run in mjtrack's own process (isolation = "none") used to feel."""

import numpy as np

from ctl_example import Constant


class _ExitsOnFloat:
    def __float__(self):
        raise SystemExit(0)


class ReturnsSystemExit(Constant):  # compute's answer raises SystemExit when numpy reads it
    def compute(self, t, p, R, v, w, ref, model):
        return [_ExitsOnFloat(), 0.0]


class ReturnsHuge(Constant):  # an integer no double holds: OverflowError when numpy reads it
    def compute(self, t, p, R, v, w, ref, model):
        return [10 ** 400, 0]


class KeyboardInInit(Constant):  # its own KeyboardInterrupt, not the user's Ctrl-C
    def __init__(self):
        raise KeyboardInterrupt


class GetattrExits(Constant):  # any attribute mjtrack reads raises SystemExit
    def __getattr__(self, name):
        raise SystemExit(0)
