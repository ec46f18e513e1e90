"""A user's module with a side effect at import: it says so on its stderr (a file it made in a temporary
directory would stay in its own private one)."""

import os

from ctl_example import Constant  # noqa: F401  (the class a scenario names)

os.write(2, b"ctl_import_marker: imported\n")
