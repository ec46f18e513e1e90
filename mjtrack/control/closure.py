"""Which files a user's controller is made of: its closure, found without importing the user's code.

Provenance and ``--resume`` hash these files, and a controller's cache of compiled code is keyed by them
(``mjtrack.control.isolate.identity``): a helper module the controller imports decides its numbers as
much as the target's own file does. ``closure`` is what a child's import brought in; ``static_closure``
is what the parent reads in the modules' text, finding each on ``sys.path`` with ``locate``.
"""

from __future__ import annotations

import ast
import os
import sys
import sysconfig


def closure(before: set[str]) -> list[str]:
    """The files of the user's modules (outside the standard library, site-packages and mjtrack) that
    were imported since ``before`` (names in ``sys.modules``), with every user module their text imports
    anywhere, a function's body included: a helper imported only once ``compute`` runs decides the
    numbers too, and a build never imports it."""
    roots = _roots()
    # a copy first: a finalizer the garbage collector runs mid-iteration can import (the child's own garbage's;
    # the parent's is frozen in it, isolate.fork), and "dictionary changed size during iteration" follows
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


def _within(path: str, root: str) -> bool:
    """Whether ``path`` is ``root`` or lies below it (both real, absolute paths)."""
    return path == root or path.startswith(root.rstrip(os.sep) + os.sep)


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
    try:
        tree = ast.parse(open(path, "rb").read())
    except (OSError, SyntaxError, ValueError, RecursionError, MemoryError):
        return set(), set()
    names, files = set(), set()
    constants, aliases = _constants(tree), _aliases(tree)
    for node in ast.walk(tree):
        if isinstance(node, ast.Call) and (how := _importer(node.func, aliases)):  # import_module("helper")
            more, found = _imported_by_name(node, how, path, constants)
            names, files = names | more, files | found
        elif isinstance(node, ast.Import):
            names |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level:
            files |= _relative(path, node.level, node.module, [a.name for a in node.names])
        elif isinstance(node, ast.ImportFrom) and node.module:
            names |= {node.module, *(f"{node.module}.{a.name}" for a in node.names)}
    names |= {name.rsplit(".", i)[0] for name in names for i in range(1, name.count(".") + 1)}
    return names, files


#: The functions that import a module by name, and where each is found.
_IMPORTERS = {"import_module": "importlib", "__import__": "builtins"}


def _importer(func, aliases: dict[str, str]) -> str | None:
    """Which of ``_IMPORTERS`` the expression ``func`` is: by its name, as an attribute (``importlib.``),
    under an alias of ``aliases``, or fetched by ``getattr(importlib, "import_module")``; else None."""
    if isinstance(func, ast.Name):
        return aliases.get(func.id) or (func.id if func.id in _IMPORTERS else None)
    if isinstance(func, ast.Attribute):
        return func.attr if func.attr in _IMPORTERS else None
    if isinstance(func, ast.Call) and isinstance(func.func, ast.Name) and func.func.id == "getattr" \
            and len(func.args) >= 2 and (name := _literal(func.args[1], {})) in _IMPORTERS:
        return name
    return None


def _aliases(tree) -> dict[str, str]:
    """name -> the importer of ``_IMPORTERS`` it is bound to anywhere in ``tree``: ``from importlib import
    import_module as im``, or an assignment ``im = importlib.import_module`` (chains of them too)."""
    aliases = {a.asname or a.name: a.name for node in ast.walk(tree) if isinstance(node, ast.ImportFrom)
               for a in node.names if _IMPORTERS.get(a.name) == node.module}
    assigned = [(t.id, node.value) for node in ast.walk(tree) if isinstance(node, ast.Assign)
                for t in node.targets if isinstance(t, ast.Name)]
    while True:  # to a fixed point: ``b = a`` after ``a = importlib.import_module``
        more = {name: how for name, value in assigned if name not in aliases and (how := _importer(value, aliases))}
        if not more:
            return aliases
        aliases |= more


def _constants(tree) -> dict[str, str]:
    """The module's string constants: a name assigned a literal string at its top level and bound nowhere
    else in it (a second binding, a parameter or a loop variable of that name could hold anything)."""
    candidates = {t.id: value for node in tree.body if isinstance(node, ast.Assign) and len(node.targets) == 1
                  and isinstance(t := node.targets[0], ast.Name) and (value := _literal(node.value, {})) is not None}
    bound = {}
    for node in ast.walk(tree):
        for name in _binds(node):
            bound[name] = bound.get(name, 0) + 1
    return {name: value for name, value in candidates.items() if bound.get(name) == 1}


def _binds(node) -> list[str]:
    """The names ``node`` binds (or deletes) in its scope."""
    if isinstance(node, ast.Name) and not isinstance(node.ctx, ast.Load):
        return [node.id]
    if isinstance(node, ast.arg):
        return [node.arg]
    if isinstance(node, ast.alias):
        return [(node.asname or node.name).partition(".")[0]]
    if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
        return [node.name]
    if isinstance(node, (ast.ExceptHandler, ast.MatchAs, ast.MatchStar)) and node.name:
        return [node.name]
    if isinstance(node, ast.MatchMapping) and node.rest:
        return [node.rest]
    return []


def _literal(node, constants: dict[str, str]) -> str | None:
    """The string ``node`` is where its text fixes it: a literal, an f-string without placeholders, or a
    name of the module's ``constants``; None for anything computed."""
    if isinstance(node, ast.Constant) and isinstance(node.value, str):
        return node.value
    if isinstance(node, ast.JoinedStr) and all(isinstance(v, ast.Constant) for v in node.values):
        return "".join(v.value for v in node.values)
    if isinstance(node, ast.Name):
        return constants.get(node.id)
    return None


def _imported_by_name(call, how: str, path: str, constants: dict[str, str]) -> tuple[set[str], set[str]]:
    """(absolute module names, files) that ``call``, a call of ``how`` (``import_module`` or ``__import__``) in
    ``path``, imports, where its name is literal (``_literal``), by position or keyword: a relative name with a
    literal package or ``__package__`` (the file's own), or ``__import__``'s literal ``level`` and ``fromlist``."""
    import importlib.util

    params = ("name", "package") if how == "import_module" else ("name", "globals", "locals", "fromlist", "level")
    given = dict(zip(params, call.args)) | {k.arg: k.value for k in call.keywords if k.arg}
    name = _literal(given.get("name"), constants)
    if name is None:
        return set(), set()
    if how == "__import__":
        level = given.get("level", ast.Constant(0))
        listed = given.get("fromlist")
        fromlist = [f for e in listed.elts if (f := _literal(e, constants))] \
            if isinstance(listed, (ast.List, ast.Tuple)) else []
        if not (isinstance(level, ast.Constant) and type(level.value) is int and level.value >= 0):
            return set(), set()
        if level.value:  # ``from .name import fromlist``
            return set(), _relative(path, level.value, name or None, fromlist)
        return ({name, *(f"{name}.{f}" for f in fromlist)} if name else set()), set()
    level = len(name) - len(name.lstrip("."))
    package = given.get("package")
    if level and isinstance(package, ast.Name) and package.id == "__package__":
        return set(), _relative(path, level, name[level:] or None, [])
    try:
        return {importlib.util.resolve_name(name, _literal(package, constants))}, set()
    except (ImportError, ValueError):
        return set(), set()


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
