"""A compiled step that raises ZeroDivisionError after t = 0.05 s (tests/test_controllers.py)."""
from ctl_compiled import _divides as step  # noqa: F401
