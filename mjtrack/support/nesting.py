"""How deep an input may nest lists and tables: one limit for a TOML file and a Python caller's table alike.

Kept free of numpy (as ``mjtrack.inputs.tomlfile``, which reads it, must be: ``mjtrack list`` stays light).
"""

from __future__ import annotations

#: How deep an input may nest arrays and tables: far past any scenario's (a handful of levels) and well
#: short of Python's recursion limit, which tomllib's parser, and each later walk of the value (validation,
#: tomli_w, deepcopy), would otherwise reach with a traceback.
MAX_DEPTH = 32


def too_deep(value) -> tuple | None:
    """Where ``value`` nests dicts, lists or tuples more than ``MAX_DEPTH`` deep: the keys and indices down
    to the first such place (``()`` for ``value`` itself), or None if it nowhere does. A walk without recursion:
    the value may be as deep as a parser went, or hold itself (a list in itself is infinitely deep)."""
    todo = [(value, ())]
    while todo:
        v, where = todo.pop()
        if len(where) > MAX_DEPTH:
            return where
        if isinstance(v, dict):
            todo += [(x, (*where, k)) for k, x in v.items()]
        elif isinstance(v, (list, tuple)):
            todo += [(x, (*where, j)) for j, x in enumerate(v)]
    return None
