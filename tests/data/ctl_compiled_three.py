"""A compiled step that answers three inputs (tests/test_controllers.py)."""
from ctl_compiled import _three as step  # noqa: F401
