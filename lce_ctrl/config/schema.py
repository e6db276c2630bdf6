"""A small declarative checker for TOML tables.

Each table is described by a dict of :class:`Key` specs. ``check_table``
rejects unknown keys, wrong types, wrong vector lengths and values outside
their physical range, always through :class:`ConfigError` so the message
names the file and the dotted key.
"""

from __future__ import annotations

import math
import re
import sys
from dataclasses import dataclass
from typing import Any, Callable

from .errors import ConfigError, count_values, did_you_mean

#: The largest float32 (the law runs in float32 and the generated C holds its constants as float: beyond it, inf).
FLT_MAX = 3.4028234663852886e38


@dataclass(frozen=True)
class Key:
    """Spec of one key: kind is 'float', 'int', 'bool', 'str', 'vector' or 'table'.

    ``length`` fixes a vector's length (an int, or a callable of the already
    parsed sibling values for lengths that depend on other keys; ``length_of``
    then names the key it follows, for the error message); ``low`` /
    ``high`` bound numbers (``high`` inclusive; ``low`` too unless ``strict``); ``required`` keys
    without ``default`` must be present; a ``required`` or ``nonempty`` string may not be blank
    (a name that names nothing).
    """

    kind: str
    default: Any = None
    required: bool = False
    length: int | Callable[[dict[str, Any]], int] | None = None
    low: float | None = None
    high: float | None = None
    strict: bool = False
    choices: tuple[str, ...] | None = None
    doc: str = ""
    nonempty: bool = False
    length_of: str = ""


def _range_text(spec: Key) -> str:
    lo = "" if spec.low is None else (f"> {spec.low}" if spec.strict else f">= {spec.low}")
    hi = "" if spec.high is None else f"<= {spec.high}"
    return " and ".join(t for t in (lo, hi) if t) or "a finite number"


def _vector_text(spec: Key, siblings: dict[str, Any]) -> str:
    """'a list of 7 numbers, one per entry of robot.link_lengths_mm (each >= -360.0 ...)'.

    A vector whose length is free, or follows another table (``arm_avoid.gains``), is 'a list
    of numbers': it said 'a list of N numbers', and N is nothing the file defines.
    """
    n = spec.length(siblings) if callable(spec.length) else spec.length
    rng = _range_text(spec)
    return (f"a list of {n} numbers" if n is not None else "a list of numbers") \
        + (f", one per entry of {spec.length_of}" if spec.length_of else "") \
        + (f" (each {rng})" if rng != "a finite number" else "")


def _expected_text(spec: Key, siblings: dict[str, Any]) -> str:
    """What a key of this spec holds, in the file's words (for a missing or mistyped key)."""
    if spec.doc:
        return spec.doc
    if spec.kind == "vector":
        return _vector_text(spec, siblings)
    if spec.kind == "float":
        return f"a number ({_range_text(spec)})"
    if spec.kind == "int":
        return f"an integer ({_range_text(spec)})"
    if spec.kind == "str":
        return "a string" + (" (one of " + ", ".join(spec.choices) + ")" if spec.choices else "")
    if spec.kind == "bool":
        return "true or false"
    return f"a {spec.kind}"


def _check_number(file: str, key: str, value: Any, spec: Key, what: str = "a number") -> float:
    """``value`` as a float within ``spec``'s range; ``what`` names the kind in messages ("an integer")."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(file, key, value, f"{what} ({_range_text(spec)})")
    try:
        v = float(value)
    except OverflowError:  # an integer beyond the float range (its digits are not worth printing)
        raise ConfigError(file, key, f"an integer of about {int(value.bit_length() * 0.30103)} digits",
                          f"a finite number ({_range_text(spec)})") from None
    if not math.isfinite(v):
        raise ConfigError(file, key, value, "a finite number")
    if spec.low is not None and (v <= spec.low if spec.strict else v < spec.low):
        raise ConfigError(file, key, value, f"{what} {_range_text(spec)}")
    if spec.high is not None and v > spec.high:
        raise ConfigError(file, key, value, f"{what} {_range_text(spec)}")
    return v


def check_value(file: str, key: str, value: Any, spec: Key, siblings: dict[str, Any]) -> Any:
    """Return ``value`` converted to its Python type, or raise ConfigError."""
    if spec.kind == "float":
        return _check_number(file, key, value, spec)
    if spec.kind == "int":
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(file, key, value, f"an integer ({_range_text(spec)})")
        _check_number(file, key, value, spec, "an integer")
        return int(value)
    if spec.kind == "bool":
        if not isinstance(value, bool):
            raise ConfigError(file, key, value, "true or false")
        return value
    if spec.kind == "str":
        if not isinstance(value, str):
            raise ConfigError(file, key, value, "a string")
        if (spec.required or spec.nonempty) and not value.strip():  # a name that names nothing (``: converged=...`` in the summary)
            raise ConfigError(file, key, value, "a non-empty string")
        if spec.choices is not None and value not in spec.choices:
            raise ConfigError(file, key, value, "one of " + ", ".join(spec.choices))
        return value
    if spec.kind == "vector":
        n = spec.length(siblings) if callable(spec.length) else spec.length
        if not isinstance(value, list):
            raise ConfigError(file, key, value, _vector_text(spec, siblings))
        if n is not None and len(value) != n:
            raise ConfigError(file, key, count_values(len(value)),
                              count_values(n) + (f", one per entry of {spec.length_of}" if spec.length_of else ""))
        return [
            _check_number(file, f"{key}[{i}]", v, spec) for i, v in enumerate(value)
        ]
    raise AssertionError(f"unknown key kind {spec.kind}")


def check_tables(file: str, data: dict[str, Any], tables: dict[str, dict[str, Key] | None]) -> None:
    """Reject what sits in the wrong place before the tables are checked one by one.

    ``tables`` maps each allowed top-level table to its key specs (None: checked
    elsewhere). A key written above the first table header, or in another
    table than its own, is named with the table it belongs in.
    """
    home = {k: t for t, specs in tables.items() if specs for k in specs}
    for name in sorted(set(data) - set(tables)):
        value = data[name]
        if isinstance(value, dict) or (isinstance(value, list) and value and isinstance(value[0], dict)):
            raise ConfigError(file, name, "an unknown table", "one of " + ", ".join(sorted(tables)))
        where = f"[{home[name]}] {name} = ..." if name in home else "a table: one of " + ", ".join(sorted(tables))
        raise ConfigError(file, name, "a key outside any table (above the first [table] line)",
                          f"it inside {where}")
    for t, specs in tables.items():
        table = data.get(t)
        if not specs or not isinstance(table, dict):
            continue
        for name in sorted(set(table) - set(specs)):
            if name in home and home[name] != t:
                raise ConfigError(file, f"{t}.{name}", "a key of another table",
                                  f"it in [{home[name]}] (keys of [{t}]: " + ", ".join(sorted(specs)) + ")")


def check_table(
    file: str, prefix: str, table: Any, specs: dict[str, Key]
) -> dict[str, Any]:
    """Validate one TOML table against ``specs`` and fill in defaults."""
    if not isinstance(table, dict):
        raise ConfigError(file, prefix, table, "a table")
    unknown = sorted(set(table) - set(specs))
    if unknown:
        raise ConfigError(
            file, f"{prefix}.{unknown[0]}" if prefix else unknown[0], "an unknown key",
            "one of " + ", ".join(sorted(specs)) + did_you_mean(unknown[0], specs),
        )
    out: dict[str, Any] = {}
    for name, spec in specs.items():
        key = f"{prefix}.{name}" if prefix else name
        if name not in table:
            if spec.required:
                raise ConfigError(file, key, "nothing (missing)", _expected_text(spec, out))
            out[name] = spec.default
            continue
        out[name] = check_value(file, key, table[name], spec, out)
    return out


try:
    import tomllib  # type: ignore[import-not-found]
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib  # type: ignore[no-redef]


def parse_toml_text(text: str) -> dict[str, Any] | None:
    """The TOML document in ``text``, or None if it is not valid TOML."""
    try:
        return tomllib.loads(text)
    except (ValueError, RecursionError):  # TOMLDecodeError, a value Python cannot convert, or nested hundreds deep
        return None


#: Largest TOML file read (64 MiB: a logged trajectory of a million waypoints is about 40 MB).
MAX_TOML_BYTES = 64 * 2**20


def read_toml(path: str) -> dict[str, Any]:
    """Parse a TOML file (a leading UTF-8 byte order mark is skipped); errors become ConfigError with the line."""
    if not str(path).strip():  # "" would name no file in the message ("" is also the current folder to Path)
        raise ConfigError(repr(str(path)), "(file)", "an empty path", "the path of a TOML file (an unset variable?)")
    try:
        with open(path, "rb") as fh:
            raw = fh.read(MAX_TOML_BYTES + 1)  # bounded: --config /dev/zero read until memory ran out
        if len(raw) > MAX_TOML_BYTES:
            raise ConfigError(path, "(file)", f"more than {MAX_TOML_BYTES // 2**20} MiB",
                              "a TOML config, scenario or fault profile (a few KB; is this the right file?)")
        # a UTF-8 byte order mark (Windows editors write one) is not TOML: tomllib would
        # report an "invalid statement" at line 1, column 1 of a file that looks right
        return tomllib.loads(raw.removeprefix(b"\xef\xbb\xbf").decode("utf-8"))
    except ConfigError:  # the size's own (a ValueError: the last clause wrapped it in a '(syntax)' error)
        raise
    except FileNotFoundError:
        raise ConfigError(path, "(file)", "no such file", "an existing TOML file") from None
    except IsADirectoryError:
        raise ConfigError(path, "(file)", "a folder", "a TOML file (not a folder)") from None
    except OSError as exc:
        raise ConfigError(path, "(file)", f"unreadable ({exc.strerror or exc})", "a readable TOML file") from None
    except UnicodeDecodeError as exc:  # tomllib decodes the bytes itself: not a ConfigError of its own
        raise ConfigError(path, "(file)", f"bytes that are not UTF-8 (at byte {exc.start})",
                          "a UTF-8 text file (TOML is UTF-8)", line=exc.object[:exc.start].count(b"\n") + 1) from None
    except tomllib.TOMLDecodeError as exc:
        # FILE:LINE: as for every other mistake (an editor jumps to it); tomllib gives the line in its text
        at = re.search(r"at line (\d+), column \d+", str(exc))
        raise ConfigError(path, "(syntax)", str(exc), "valid TOML", line=int(at[1]) if at else None) from None
    except RecursionError:  # arrays or inline tables nested hundreds deep: the reader recurses once per level
        raise ConfigError(path, "(syntax)", "values nested too deep for the TOML reader (hundreds of [ or { levels)",
                          "valid TOML of a config, scenario or fault profile (its values nest two or three levels)") from None
    except ValueError as exc:  # e.g. an integer of more digits than Python converts
        if "int_max_str_digits" in str(exc) or "digits" in str(exc) and "integer" in str(exc):
            raise ConfigError(path, "(syntax)", f"an integer of more than {getattr(sys, 'get_int_max_str_digits', lambda: 4300)()} digits",
                              "numbers a config can hold (a float32 reaches about 3.4e38)") from None
        raise ConfigError(path, "(syntax)", str(exc), "valid TOML with values Python can read") from None
