"""The one JSON loader of every file handeye reads: ``json.loads`` with repeated keys refused.

Python's ``json`` keeps the last of a key given twice in one object, silently, so a hand-edited
or tampered file could say two things and mean the second.  The fast C scanner checks the keys
of every object (:func:`_unique`); only a file that repeats one is parsed again by the pure-Python
scanner, to find the line of the second occurrence for the message.
"""

from __future__ import annotations

import json
import json.decoder
import json.scanner


class DuplicateKeyError(ValueError):
    """A key given twice in one JSON object; ``key`` and ``line`` (1-based, when located)."""

    def __init__(self, key: str, line: int | None = None):
        self.key, self.line = key, line
        where = f"line {line}: " if line is not None else ""
        super().__init__(f"{where}key {key[:80]!r} is given twice in one object (which one is meant?); keep one")


def _unique(pairs):
    out = dict(pairs)
    if len(out) < len(pairs):
        seen = set()
        for k, _ in pairs:
            if k in seen:
                raise DuplicateKeyError(k)
            seen.add(k)
    return out


def _line_of_duplicate(text: str) -> DuplicateKeyError:
    """The first repeated key of ``text`` with the line of its second occurrence."""
    dec = json.JSONDecoder()

    def parse_object(s_and_end, strict, scan_once, object_hook, object_pairs_hook, memo=None, _w=None):
        s, end = s_and_end
        found, value_ends = [], []

        def hook(pairs):
            found.append(pairs)
            return dict(pairs)

        def scan_value(string, idx):            # this object's own values (nested ones scan apart)
            value, stop = scan_once(string, idx)
            value_ends.append(stop)
            return value, stop

        obj, stop = json.decoder.JSONObject(s_and_end, strict, scan_value, None, hook,
                                            memo if memo is not None else {})
        seen = set()
        for i, (k, _) in enumerate(found[0]):
            if k in seen:           # a key starts at the first '"' after the previous value
                at = s.find('"', value_ends[i - 1])
                raise DuplicateKeyError(k, s.count("\n", 0, at) + 1 if at >= 0 else None)
            seen.add(k)
        return obj, stop

    dec.parse_object = parse_object
    dec.scan_once = json.scanner.py_make_scanner(dec)
    try:
        dec.decode(text)
    except DuplicateKeyError as e:
        return e
    return DuplicateKeyError("?")  # pragma: no cover - the fast scan found one


def loads(text: str):
    """``json.loads(text)`` with a key repeated in one object refused (:class:`DuplicateKeyError`,
    naming the key and its line); other parse errors are ``json.JSONDecodeError`` as usual."""
    try:
        return json.loads(text, object_pairs_hook=_unique)
    except DuplicateKeyError:
        raise _line_of_duplicate(text) from None
