"""Which files a user's controller is made of: its closure, found without importing the user's code.

Provenance and ``--resume`` hash these files, and a controller's cache of compiled code is keyed by them
(``mjtrack.control.isolate.identity``): a helper module the controller imports decides its numbers as
much as the target's own file does. ``closure`` is what a child's import brought in; ``static_closure``
is what the parent reads in the modules' text, finding each on ``sys.path`` with ``locate``.
"""

from __future__ import annotations

import os
import sys
import sysconfig


def closure(before: set[str]) -> list[str]:
    """The files of the user's modules (outside the standard library, site-packages and mjtrack) that
    were imported since ``before`` (names in ``sys.modules``), with every user module their text imports
    anywhere, a function's body included: a helper imported only once ``compute`` runs decides the
    numbers too, and a build never imports it."""
    roots = _roots()
    # a copy first: a finalizer the garbage collector runs mid-iteration can import (the flaky "dictionary
    # changed size during iteration" of test_every_module_a_controller_reaches_is_part_of_its_identity)
    return _walk([f for name, module in sys.modules.copy().items() if name not in before
                  and (f := _user_file(getattr(module, "__file__", None), roots))], roots)


def static_closure(target: str) -> list[str]:
    """``closure`` as the parent finds it without running anything of the user's: the target module's file
    and every user module its text imports, transitively, found on ``sys.path`` without importing a package."""
    roots = _roots()
    first = _user_file(locate(target.partition(":")[0]), roots)
    return _walk([first] if first else [], roots)


def _walk(todo: list[str], roots: set[str]) -> list[str]:
    out = set()
    while todo:
        f = todo.pop()
        if f not in out:
            out.add(f)
            names, files = _imports(f)
            todo += [g for name in names if (g := _user_file(locate(name), roots))]
            todo += [g for h in files if (g := _user_file(h, roots))]
    return sorted(out)


def _roots() -> set[str]:
    """The directories whose modules are not the user's: the standard library, site-packages, mjtrack."""
    roots = {os.path.realpath(p) for key in ("stdlib", "platstdlib", "purelib", "platlib")
             if (p := sysconfig.get_paths().get(key))}
    roots.add(os.path.realpath(os.path.dirname(os.path.dirname(__file__))))
    return roots


def _user_file(f, roots: set[str]) -> str | None:
    """``f``'s real path where it is a regular file of a Python module outside ``roots``; else None (a FIFO,
    a device or a directory named by a child would hang or flood the hash that provenance takes)."""
    import importlib.machinery
    import stat

    from .isolate import _within  # late: isolate imports this module

    if not isinstance(f, str) or not f.endswith(tuple(importlib.machinery.all_suffixes())):
        return None
    try:
        real = os.path.realpath(f)
        if not os.path.lexists(real):  # a module in a zip archive on sys.path: the archive is its file
            real = _archive_of(real)
        if real is None or not stat.S_ISREG(os.stat(real).st_mode):
            return None
    except (OSError, ValueError):
        return None
    return None if any(_within(real, r) for r in roots) else real


def _archive_of(path: str) -> str | None:
    """The zip archive ``path`` lies in (``lib.zip/helper.py``), if it does."""
    import zipfile

    head = os.path.dirname(path)
    while head and head != os.path.dirname(head):
        if os.path.isfile(head):
            return head if zipfile.is_zipfile(head) else None
        head = os.path.dirname(head)
    return None


def _imports(path: str) -> tuple[set[str], set[str]]:
    """What ``path``'s text imports, wherever in it: the absolute module names (with their packages: each
    runs its ``__init__``), and the files its relative imports name (``from .helper import GAIN``),
    found beside it on disk."""
    import ast

    try:
        tree = ast.parse(open(path, "rb").read())
    except (OSError, SyntaxError, ValueError, RecursionError, MemoryError):
        return set(), set()
    names, files = set(), set()
    aliases = {a.asname or a.name for node in ast.walk(tree) if isinstance(node, ast.ImportFrom)
               and node.module == "importlib" for a in node.names if a.name == "import_module"}
    for node in ast.walk(tree):
        if isinstance(node, ast.Call) and (name := _imported_by_name(node, aliases)):  # import_module("helper")
            names.add(name)
        elif isinstance(node, ast.Import):
            names |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level:
            files |= _relative(path, node.level, node.module, [a.name for a in node.names])
        elif isinstance(node, ast.ImportFrom) and node.module:
            names |= {node.module, *(f"{node.module}.{a.name}" for a in node.names)}
    names |= {name.rsplit(".", i)[0] for name in names for i in range(1, name.count(".") + 1)}
    return names, files


def _imported_by_name(call, aliases: set[str]) -> str | None:
    """The absolute module name ``call`` imports, where it is ``importlib.import_module``'s or ``__import__``'s
    (or an alias's: ``from importlib import import_module as im``) with a literal name, given by position or
    keyword (a relative one with a literal package); None for any other call."""
    import ast
    import importlib.util

    func = call.func
    name = func.id if isinstance(func, ast.Name) else func.attr if isinstance(func, ast.Attribute) else None
    if name not in ("import_module", "__import__") and not (isinstance(func, ast.Name) and name in aliases):
        return None
    given = dict(zip(("name", "package"), call.args)) | {k.arg: k.value for k in call.keywords if k.arg}
    literal = {k: v.value for k, v in given.items() if isinstance(v, ast.Constant) and isinstance(v.value, str)}
    if "name" not in literal:
        return None
    try:
        return importlib.util.resolve_name(literal["name"], literal.get("package"))
    except (ImportError, ValueError):
        return None


def _relative(path: str, level: int, module: str | None, aliases: list[str]) -> set[str]:
    """The files a relative import in ``path`` names: ``module`` (dotted) and each of ``aliases`` under it,
    ``level`` packages up from ``path``'s own, with the packages' ``__init__`` files on the way."""
    import importlib.machinery

    base = os.path.dirname(os.path.abspath(path))
    for _ in range(level - 1):
        base = os.path.dirname(base)
    head = module.split(".") if module else []
    out = set()
    for parts in [head] + [head + [a] for a in aliases if a != "*"]:
        for i in range(len(parts) + 1):
            where = os.path.join(base, *parts[:i])
            candidates = [os.path.join(where, "__init__.py")]
            if i:
                candidates += [where + suffix for suffix in importlib.machinery.all_suffixes()]
            out |= {c for c in candidates if os.path.isfile(c)}
    return out


def locate(name: str) -> str | None:
    """The file of module ``name`` on ``sys.path``, found as the import system finds it but without
    importing anything (``importlib.util.find_spec`` runs a dotted name's packages' ``__init__``); None
    where there is none, or it is not a file.

    Each component is looked up in its parent's search path as ``PathFinder`` does: the first regular
    package or module wins, and directories without an ``__init__`` before it are the portions of a
    namespace package, the next component's search path. Walked here, not asked of ``PathFinder``: for
    a namespace package whose parent is not imported it raises KeyError (``_NamespacePath``), and what
    it caches is the import system's, not ours to fill."""
    parts = name.split(".") if isinstance(name, str) else []
    if not parts or not all(part.isidentifier() for part in parts):
        return None
    search = [p for p in sys.path if isinstance(p, str)]
    for i, part in enumerate(parts):
        found = _find(".".join(parts[:i + 1]), part, search)
        if found is None:
            return None
        origin, search = found
        if i < len(parts) - 1 and search is None:  # a module, not a package: it has no submodules
            return None
    return origin


def _find(fullname: str, part: str, search: list[str]) -> tuple[str | None, list[str] | None] | None:
    """(origin, submodule search path or None for a plain module) of ``part`` in the entries ``search``;
    a namespace package's origin is None. None where nothing on ``search`` is it."""
    import importlib.machinery as m

    suffixes = m.EXTENSION_SUFFIXES + m.SOURCE_SUFFIXES + m.BYTECODE_SUFFIXES  # FileFinder's order
    portions = []
    for entry in search:
        base = os.path.join(entry or os.getcwd(), part)
        if not os.path.isdir(entry or os.curdir):  # a zip archive on sys.path, or its subdirectory
            spec = _zipped(fullname, entry)
            if spec is not None and spec[0] is not None:
                return spec
            portions += spec[1] if spec is not None else []  # a namespace package's portion in the archive
            continue
        if os.path.isdir(base):
            init = next((f for s in suffixes if _regular(f := os.path.join(base, "__init__" + s))), None)
            if init is not None:
                return init, [base]
        module = next((f for s in suffixes if _regular(f := base + s)), None)
        if module is not None:
            return module, None
        if os.path.isdir(base):
            portions.append(base)
    return (None, portions) if portions else None


def _zipped(fullname: str, entry: str) -> tuple[str | None, list[str] | None] | None:
    """``_find``'s answer from ``zipimport`` where ``entry`` is (in) a zip archive, a regular file: it reads
    the archive's directory and imports nothing."""
    import zipimport

    archive = _archive_of(os.path.join(os.path.abspath(entry), "_"))
    if archive is None:
        return None
    try:
        spec = zipimport.zipimporter(entry).find_spec(fullname)
    except Exception:  # a damaged archive holds no module of the user's
        return None
    if spec is None:
        return None
    search = list(spec.submodule_search_locations) if spec.submodule_search_locations is not None else None
    return (spec.origin if spec.loader is not None else None), search


def _regular(path: str) -> bool:
    """Whether ``path`` is a regular file (what the import system loads; a FIFO there would hang a read)."""
    import stat

    try:
        return stat.S_ISREG(os.stat(path).st_mode)
    except (OSError, ValueError):
        return False
