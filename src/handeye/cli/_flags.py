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
    "refine": "--no-refine",             # refine=False
    "method": "--method",
    "pairing": "--pairing",
}
#: Options whose parameter is False in the library's words (``refine=False`` is ``--no-refine``).
NEGATED = {"refine"}
#: What a bare ``noise=`` (the given noise a check needs) is on the command line.
GIVEN_NOISE_FLAGS = "--robot-noise/--sensor-noise"
_BARE_NOISE = re.compile(r"(?<![\w.\-])noise=(?![\w'\"])")

# name=True | name='v' | name="v" | name=TOKEN | name= (bare), for the names above only
_PARAMETER = re.compile(r"(?<![\w.\-])(" + "|".join(sorted(PARAMETER_FLAGS, key=len, reverse=True)) + r")="
                        r"(?:(True)\b|'([^']*)'|\"([^\"]*)\"|([A-Za-z0-9_](?:[A-Za-z0-9_:.,/+-]*[A-Za-z0-9_])?))?")


def _flag(m: re.Match) -> str:
    flag = PARAMETER_FLAGS[m.group(1)]
    value = next((v for v in m.group(3, 4, 5) if v is not None), None)
    if m.group(1) in NEGATED:
        return flag if value == "False" else m.group(0)
    return flag if value is None else f"{flag} {value}"


def cli_words(text) -> str:
    """``text`` with the library's parameter names (``robust=True``) as the command's options."""
    return _BARE_NOISE.sub(GIVEN_NOISE_FLAGS, _PARAMETER.sub(_flag, str(text)))
