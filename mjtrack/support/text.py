"""Text as a terminal shows it: what mjtrack prints never acts on the terminal it is printed to."""

from __future__ import annotations


def shown(text: str) -> str:
    """``text`` with each character a terminal would act on or cannot encode (an escape sequence's ESC, a
    carriage return, a backspace, a lone surrogate from a path that is not UTF-8) written out as ``\\xNN``
    or ``\\uNNNN``; line breaks are kept. A scenario's name ``"\\u001b[2K\\rok"`` would otherwise erase the
    line mjtrack printed and put "ok" in its place."""
    return "\n".join("".join(c if c.isprintable() else c.encode("unicode_escape").decode("ascii") for c in line)
                     for line in text.split("\n"))


def one_line(text: str) -> str:
    """``text`` on one line (its runs of white space one space each), shown as by ``shown``."""
    return shown(" ".join(text.split()))


def utf8(key: str, value: str) -> str:
    """``value`` if it is text that UTF-8 can encode, else a ConfigError naming ``key``.

    A lone surrogate is what Python makes of a file name's bytes that are not UTF-8 (``h\\xff.toml`` on the
    command line) or what a caller can put in any str; no TOML file can hold one. mjtrack writes names and
    paths into UTF-8 files (scenario.toml, summary.json, report.html), so it refuses them at the door,
    before a run, not with a UnicodeEncodeError after it."""
    try:
        value.encode("utf-8")
    except UnicodeEncodeError as exc:
        from ..errors import ConfigError

        raise ConfigError(key, f"expected UTF-8 text (mjtrack writes it into UTF-8 files); got "
                               f"'{shown(value[:60])}', whose character at index {exc.start} is not UTF-8 "
                               "(a file name's bytes that are not UTF-8 arrive so)") from None
    return value
