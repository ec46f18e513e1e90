"""A user's module that fails while it is imported (a missing licence file, say)."""

raise RuntimeError("no licence file")
