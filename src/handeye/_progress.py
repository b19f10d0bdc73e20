"""The one progress helper: feedback on a terminal for long work, nothing anywhere else.

Every long-running step (Monte Carlo trials, bag reading, large pose files, the CLI's stages)
asks here whether to show progress and gets either a bar or a note.  ``progress=True`` shows it,
``False`` never does, ``None`` (the default everywhere) shows it only when the work is large and
stderr is a terminal, so logs, pipes and tests stay clean.

- :func:`bar`: a ``tqdm`` bar (``None`` when not shown or when tqdm is not installed: it is an
  optional dependency), used as ``bar.update(k)`` / ``bar.close()``.
- :func:`note`: a callable ``note(message)`` printing one-line stage notes on stderr (no
  dependency); ``overwrite=True`` keeps them on one terminal line until ``note("done")``,
  ``timed=True`` prefixes the seconds since the note was made.
"""

from __future__ import annotations

import sys
import time
from typing import Callable


def stderr():
    """The stream progress is drawn on: stderr below the command's escaping of control characters
    (:class:`handeye.cli._flags.EscapedStream`), since its ``\\r`` and erase-line codes are the
    display's own."""
    return getattr(sys.stderr, "unescaped", sys.stderr)


def wanted(progress: bool | None, large: bool = True) -> bool:
    """Whether to show progress: as asked, or (``None``) for large work on a terminal."""
    if progress is not None:
        return bool(progress)
    if not large:
        return False
    try:
        return sys.stderr.isatty()
    except (AttributeError, ValueError):          # replaced or closed stderr
        return False


def bar(total: int, *, desc: str, unit: str, progress: bool | None = None, large: bool = True):
    """A tqdm progress bar of ``total`` units on stderr, or ``None`` (not wanted, or no tqdm)."""
    if not wanted(progress, large):
        return None
    try:
        from tqdm import tqdm
    except ImportError:
        return None
    return tqdm(total=total, desc=desc, unit=unit, file=stderr(), leave=False)


def note(label: str, *, progress: bool | None = None, large: bool = True, overwrite: bool = False,
         timed: bool = False) -> Callable[[str], None]:
    """A function printing ``label: message`` notes on stderr, or doing nothing when not wanted."""
    if not wanted(progress, large):
        return lambda msg: None
    t0 = time.perf_counter()

    def say(msg: str) -> None:
        text = f"{label}: [{time.perf_counter() - t0:6.1f} s] {msg}" if timed else f"{label}: {msg}"
        if overwrite:
            print(f"\r{text}\033[K", end="" if msg != "done" else "\n", file=stderr(), flush=True)
        else:
            print(text, file=sys.stderr, flush=True)

    return say
