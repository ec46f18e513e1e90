"""User controllers that end their process while built or reset (tests/test_isolation.py)."""

import ctypes
import os

from ctl_example import Constant


class ExitsInInit(Constant):
    def __init__(self):
        os._exit(0)


class SegfaultsInInit(Constant):
    def __init__(self):
        ctypes.string_at(0)


class ExitsInReset(Constant):
    def reset(self):
        os._exit(7)
