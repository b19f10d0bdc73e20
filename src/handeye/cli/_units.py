"""Lengths with their unit on the command line (``--camera-sigma 0.5mm,0.5mm,1.5mm``)."""

from __future__ import annotations

from ..errors import HandEyeError, UsageError
from ._options import _floats


#: Length units a sigma may carry (``0.5mm``), in metres.
LENGTH_UNITS = {"m": 1.0, "cm": 1e-2, "mm": 1e-3, "um": 1e-6}


def _lengths(text, flag: str, n=(1, 3), *, bare_units: str) -> tuple[list, bool]:
    """Comma-separated lengths, each with its unit (``0.5mm,0.5mm,1.5mm``), in metres; and
    whether the values were bare numbers (read in ``bare_units``, the deprecated form).

    A unit on some values but not on others is refused: ``0.5,0.5,1.5mm`` could mean either."""
    import re

    items = [t.strip() for t in str(text).split(",") if t.strip()]
    found = [re.fullmatch(r"(.*?\d\.?)\s*(" + "|".join(LENGTH_UNITS) + r")", t) for t in items]
    if any(found) and not all(found):
        raise UsageError(f"{flag} {text}: give every value its unit (e.g. 0.5mm,0.5mm,1.5mm), or none")
    if all(found) and found:
        numbers = _floats(",".join(m.group(1) for m in found), flag, n)
        return [v * LENGTH_UNITS[m.group(2)] for v, m in zip(numbers, found)], False
    return [v * LENGTH_UNITS[bare_units] for v in _floats(text, flag, n)], True


def _sigmas(text, flag: str, units: str) -> list | None:
    """One or three non-negative sigmas with their unit (:func:`_lengths`), in metres; a bare
    sigma (deprecated: it took ``--units``, so 0.5 with ``--units m`` was 500 mm) is read in
    ``units`` with a warning that says what it was read as."""
    if text is None:
        return None
    s, bare = _lengths(text, flag, (1, 3), bare_units=units)
    if any(v < 0 for v in s):
        raise HandEyeError(f"{flag}: sigmas must not be negative")
    if bare:
        import sys

        print(f"handeye: warning: {flag} {text} has no unit: read in --units {units} as "
              f"{', '.join(f'{1e3 * v:g}' for v in s)} mm; give the unit with each value (e.g. "
              f"{','.join(f'{1e3 * v:g}mm' for v in s)}); bare sigmas are deprecated", file=sys.stderr)
    return s
