"""Library messages in command-line words.

The library's errors and warnings name its Python parameters (``robust=True``,
``units='mm'``, ``robot_frames=PARENT:CHILD``); the command translates them to its own options
(``--robust``, ``--units mm``, ``--robot-frames PARENT:CHILD``) wherever it prints a library
message: errors, warnings, result summaries.
"""

from __future__ import annotations

import re

#: Python parameter -> command-line option.
PARAMETER_FLAGS = {
    "robust": "--robust",
    "units": "--units",
    "robot_units": "--robot-units",
    "sensor_units": "--sensor-units",
    "orthonormalize": "--orthonormalize",
    "sync": "--sync",
    "bag": "--bag",
    "robot": "--robot",
    "sensor": "--sensor",
    "robot_frames": "--robot-frames",
    "sensor_frames": "--sensor-frames",
    "robot_topic": "--robot-topic",
    "sensor_topic": "--sensor-topic",
    "setup": "--setup",
    "intrinsics": "--intrinsics",
    "camera_frame": "--camera-frame",
    "camera_T_optical": "--camera-transform",
    "parent": "--parent-frame",
    "child": "--child-frame",
    "estimate_scale": "--estimate-scale",
    "camera_yaw": "--camera-yaw",
    "max_offset": "--max-offset",
    "offset": "--offset",
    "camera_z": "--camera-z",
    "refine": "--no-refine",             # refine=False
    "method": "--method",
    "pairing": "--pairing",
}
#: Options whose parameter is False in the library's words (``refine=False`` is ``--no-refine``).
NEGATED = {"refine"}
#: What a bare ``noise=`` (the given noise a check needs) is on the command line.
GIVEN_NOISE_FLAGS = "--robot-noise/--sensor-noise"
_BARE_NOISE = re.compile(r"(?<![\w.\-])noise=(?![\w'\"])")

# name=True | name='v' | name="v" | name=TOKEN (a leading minus kept) | name= (bare), for the names above only
_PARAMETER = re.compile(r"(?<![\w.\-])(" + "|".join(sorted(PARAMETER_FLAGS, key=len, reverse=True)) + r")="
                        r"(?:(True)\b|'([^']*)'|\"([^\"]*)\"|(-?[A-Za-z0-9_](?:[A-Za-z0-9_:.,/+-]*[A-Za-z0-9_])?))?")


def _flag(m: re.Match) -> str:
    flag = PARAMETER_FLAGS[m.group(1)]
    value = next((v for v in m.group(3, 4, 5) if v is not None), None)
    if m.group(1) in NEGATED:
        return flag if value == "False" else m.group(0)
    return flag if value is None else f"{flag} {value}"


def cli_words(text, *, one_line: bool = False) -> str:
    """``text`` with the library's parameter names (``robust=True``) as the command's options;
    ``one_line``: also escaped as one line (:func:`terminal_text`), for a warning or an error."""
    words = _BARE_NOISE.sub(GIVEN_NOISE_FLAGS, _PARAMETER.sub(_flag, str(text)))
    return terminal_text(words, one_line=True) if one_line else words


# ---- the terminal: what the command prints ------------------------------------------------------

#: Control characters (C0 but tab and newline, DEL, C1) and lone surrogates (the undecodable bytes
#: of a non-UTF-8 file name): never sent raw to a terminal.  One-line messages escape tab and
#: newline as well.
_UNSAFE = re.compile("[\x00-\x08\x0b-\x1f\x7f-\x9f\ud800-\udfff]")
_UNSAFE_LINE = re.compile("[\x00-\x1f\x7f-\x9f\ud800-\udfff]")
_NAMED = {"\n": "\\n", "\r": "\\r", "\t": "\\t"}


def _escape(m: re.Match) -> str:
    c = m.group(0)
    n = ord(c)
    if c in _NAMED:
        return _NAMED[c]
    if 0xDC80 <= n <= 0xDCFF:           # a byte that is not UTF-8, held by surrogateescape
        return f"\\x{n - 0xDC00:02x}"
    return f"\\x{n:02x}" if n < 0x100 else f"\\u{n:04x}"


def terminal_text(text, *, one_line: bool = False) -> str:
    """``text`` as the command prints it: control characters as escapes (``ESC`` as ``\\x1b``,
    ``BEL`` as ``\\x07``, ``CR`` as ``\\r``), a file name's undecodable bytes as ``\\xNN``;
    ``one_line`` (errors, warnings) escapes newlines and tabs too, so a name read from a file
    can neither drive the terminal nor forge a line of output."""
    return (_UNSAFE_LINE if one_line else _UNSAFE).sub(_escape, str(text))


class EscapedStream:
    """A text stream that writes through :func:`terminal_text`: installed as ``sys.stdout`` and
    ``sys.stderr`` by :func:`handeye.cli.main`, the one boundary where the command's text meets
    the terminal.  ``unescaped`` is the stream below (for the progress display's own ``\\r``)."""

    def __init__(self, stream):
        self.unescaped = stream

    def write(self, text) -> int:
        self.unescaped.write(terminal_text(text))
        return len(text)

    def __getattr__(self, name):
        return getattr(self.unescaped, name)
