"""How often a progress bar redraws: often on a terminal, rarely into a log.

tqdm redraws up to ten times a second; written to a file or a CI log (stderr not a terminal),
a three-minute calibration left hundreds of carriage-return redraws in it. Into a log one line
every 15 s still shows that the work goes on.
"""

from __future__ import annotations

import sys

#: seconds between redraws when stderr is not a terminal
LOG_INTERVAL_S = 15.0


def redraw_interval() -> float:
    """tqdm's ``mininterval`` for a bar on stderr."""
    try:
        return 0.1 if sys.stderr.isatty() else LOG_INTERVAL_S
    except (AttributeError, ValueError):  # no stderr, or a closed one
        return LOG_INTERVAL_S
