"""The one exception type for user configuration mistakes, and a did-you-mean for mistyped names."""

from __future__ import annotations

import datetime
import os
import re
import reprlib
from typing import Iterable

#: ``table[2].name[0][1]``: a table (an array of tables' entry), then a key; list indices after it
_KEY_PATH = re.compile(r"^(?P<table>[A-Za-z0-9_-]+)(?:\[(?P<entry>\d+)\])?(?:\.(?P<name>[A-Za-z0-9_-]+))?"
                       r"(?:\[(?P<index>\d+)\])?(?:\[\d+\])*$")
_HEADER = re.compile(r"^\s*(?P<open>\[\[?)\s*(?P<table>[A-Za-z0-9_.-]+)\s*\]\]?")
#: Largest file searched for a key's line (a config, scenario or fault profile is a few KB).
_LINE_SEARCH_BYTES = 4 * 2**20


def _shipped(file: str) -> bool:
    """A bare file name of a shipped config or scenario (its source is the name, not a path to open here).

    A bare name that is a file in the current folder is the user's own (a copy of a shipped file,
    ``--config planar7.toml`` after ``cp``): that one is searched for the key's line."""
    if os.sep in file or (os.altsep and os.altsep in file) or os.path.isfile(file):
        return False
    from importlib import resources

    data = resources.files("lce_ctrl") / "data"
    return (data / file).is_file() or (data / "scenarios" / file).is_file()


def count_values(n: int) -> str:
    """``1 value``, ``3 values``: a count for the messages."""
    return f"{n} value" + ("" if n == 1 else "s")


def key_line(file: str, key: str) -> int | None:
    """The line (1-based) of the TOML file ``file`` where ``key`` is set, or its table's header; None if unknown.

    ``key`` is the dotted name a ConfigError gives (``robot.joint_min_deg[0]``, ``obstacles[1].radius_mm``,
    ``object``, ``seed``): a key written ``name = ...`` on a line of its own under its ``[table]`` (or
    ``[[table]]``: the entry'th one) is found; a key missing from its table gives the header (where to add
    it); anything else (a dotted or inline key, a key of the command line) gives None.
    """
    m = _KEY_PATH.match(key)
    if m is None or not file or file.startswith("(") or _shipped(file):
        return None
    try:
        if not os.path.isfile(file) or os.path.getsize(file) > _LINE_SEARCH_BYTES:
            return None
        with open(file, encoding="utf-8-sig", errors="replace") as fh:  # tomllib reads a BOM file too
            lines = fh.read().splitlines()
    except OSError:
        return None
    table, entry, name = m["table"], int(m["entry"] or 0), m["name"]
    if name is None:  # a key of its own, or a table: ``seed`` above any table, or the header of [table]
        for i, line in enumerate(lines):
            h = _HEADER.match(line)
            if h is not None:
                break
            if re.match(rf"^\s*{re.escape(table)}\s*=", line):
                return i + 1
    current, seen, header = None, {}, None
    for i, line in enumerate(lines):
        h = _HEADER.match(line)
        if h is not None:
            t = h["table"]
            seen[t] = seen.get(t, -1) + 1
            current = (t, seen[t] if h["open"] == "[[" else 0)
            if current == (table, entry):
                header = i + 1
                if name is None:
                    return header
            continue
        if name is not None and current == (table, entry) and re.match(rf"^\s*{re.escape(name)}\s*=", line):
            if m["index"] is None:
                return i + 1
            return element_line(lines, i, int(m["index"]))
    return header


def element_line(lines: list[str], start: int, index: int) -> int:
    """The line (1-based) where element ``index`` of the array set on line ``start`` (0-based) begins.

    ``object.waypoints[2]`` was reported at the ``waypoints = [`` line, so a user had to count the rows
    of a long table to find the wrong one. Brackets, commas, strings and comments are followed as far as
    that element; an array that ends first gives the key's own line.
    """
    depth, count, quote = 0, 0, ""
    for i in range(start, len(lines)):
        text = lines[i][lines[i].index("=") + 1:] if i == start else lines[i]
        j = 0
        while j < len(text):
            c = text[j]
            if quote:
                if c == "\\" and quote == '"':
                    j += 1  # (an escaped character: not the closing quote)
                elif c == quote:
                    quote = ""
            elif c == "#":
                break  # a comment, to the end of the line
            elif depth == 1 and count == index and not c.isspace() and c not in ",]":
                return i + 1  # the element's first character
            elif c in "\"'":
                quote = c
            elif c in "[{":
                depth += 1
            elif c in "]}":
                depth -= 1
                if depth <= 0:
                    return start + 1
            elif c == "," and depth == 1:
                count += 1
            j += 1
    return start + 1


#: how much of a wrong value a message shows: a 20,000-row table or a 400-digit number is cut
#: (its start says what it was), so that an error stays one readable line
_FOUND = reprlib.Repr()
_FOUND.maxstring, _FOUND.maxlong, _FOUND.maxother = 300, 40, 80  # (300: a path is shown whole)
_FOUND.maxlist, _FOUND.maxdict, _FOUND.maxtuple, _FOUND.maxlevel = 6, 4, 6, 3


def _short(found: object) -> str:
    """``repr(found)`` for a message, shortened where it is long; an array of tables says so."""
    if isinstance(found, list) and found and all(isinstance(x, dict) for x in found):
        return f"an array of {len(found)} table{'s' if len(found) != 1 else ''} ([[...]])"
    if isinstance(found, (datetime.date, datetime.time)):  # (datetime is a date) shown as written, not datetime.date(...)
        return f"{found.isoformat()} (a TOML date or time)"
    if isinstance(found, dict):  # a table where a value or an array of tables belongs, not Python's {...}
        keys = ", ".join(list(found)[:4]) + (", ..." if len(found) > 4 else "")
        return f"a table ({keys})" if found else "an empty table"
    return _FOUND.repr(found)


class ConfigError(ValueError):
    """A configuration file is wrong; the message says where and what to do.

    Raised for user errors only, so the command line prints the message and
    exits with status 2 instead of showing a traceback. Where the key's line in
    the file can be found (:func:`key_line`), the message starts ``FILE:LINE:``
    as a compiler's does (editors jump to it); ``line`` holds it (or None).
    """

    def __init__(self, file: str, key: str, found: object, expected: str, line: int | None = None) -> None:
        self.file, self.key, self.found, self.expected = file, key, found, expected
        # ``line``: where the error was found when it is known otherwise (a TOML syntax error's line)
        self.line = line if line is not None else key_line(str(file), str(key))
        where = f"{file}:{self.line}" if self.line is not None else f"{file}"
        super().__init__(f"{where}: key '{key}': found {_short(found)}; expected {expected}")


def did_you_mean(word: str, choices: Iterable[str]) -> str:
    """``" (did you mean 'fig8'?)"`` for the choice closest to a mistyped ``word``, else ``""``.

    For the names a user types (scenarios, experiments, fault profiles): a list of every
    name says what exists, the nearest one says which was meant (``Fig8``, ``fig_8``, ``fig8.toml``).
    A case-insensitive match or a unique prefix wins, then the closest spelling (difflib).
    """
    import difflib

    options = list(choices)
    low = {c.lower(): c for c in options}
    key = word.strip().lower()
    match = low.get(key) or low.get(key.removesuffix(".toml"))
    if match is None:
        prefixed = [c for c in options if c.lower().startswith(key)] if key else []
        match = prefixed[0] if len(prefixed) == 1 else None
    if match is None:
        close = difflib.get_close_matches(key, list(low), n=1, cutoff=0.6)
        match = low[close[0]] if close else None
    return f" (did you mean '{match}'?)" if match is not None and match != word else ""
