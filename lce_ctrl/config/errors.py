"""The one exception type for user configuration mistakes, and a did-you-mean for mistyped names."""

from __future__ import annotations

from typing import Iterable


class ConfigError(ValueError):
    """A configuration file is wrong; the message says where and what to do.

    Raised for user errors only, so the command line prints the message and
    exits with status 2 instead of showing a traceback.
    """

    def __init__(self, file: str, key: str, found: object, expected: str) -> None:
        self.file, self.key, self.found, self.expected = file, key, found, expected
        super().__init__(f"{file}: key '{key}': found {found!r}; expected {expected}")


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
