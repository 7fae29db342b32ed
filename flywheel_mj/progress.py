"""Progress on long work: one bar implementation, shown only on a terminal.

A bar writes carriage-return lines to stderr, which fill a log file or a pipe with
garbage, so it is drawn only when stderr is a terminal. tqdm comes with dm-control (a
dependency); without it there is simply no bar.
"""

from __future__ import annotations

import sys
from typing import Callable


def on_terminal() -> bool:
    """Whether stderr is a terminal (where a bar or a progress line belongs)."""
    try:
        return sys.stderr.isatty()
    except (AttributeError, ValueError):
        return False


def bar(total: int, unit: str, desc: str | None = None) -> Callable[[int, int], None] | None:
    """A ``progress(done, total)`` callable that draws a bar on stderr after 1 s, or None
    when stderr is no terminal (or tqdm is missing). The bar closes when done == total."""
    if not on_terminal():
        return None
    try:
        from tqdm import tqdm
    except ImportError:
        return None
    shown = tqdm(total=total, unit=unit, desc=desc, file=sys.stderr, leave=False, delay=1.0,
                 dynamic_ncols=True)

    def update(done: int, _total: int) -> None:
        shown.update(done - shown.n)
        if done >= total:
            shown.close()
    return update
