"""A user's module with a side effect at import: it touches the file $MJTRACK_TEST_IMPORT_MARK."""

import os

from ctl_example import Constant  # noqa: F401  (the class a scenario names)

open(os.environ["MJTRACK_TEST_IMPORT_MARK"], "w").close()
