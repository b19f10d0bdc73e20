"""The noise a study or plan assumes (``sensitivity``, ``plan``), and where it came from."""

from __future__ import annotations

from ..errors import HandEyeError
from ._options import DEFAULT_NOISE_ARGS, _noise


def _assumed_noise(args) -> tuple:
    """The noise a study or plan assumes, and where it came from: the noise flags when any is
    given; else the noise a ``--calibration`` result estimated (:func:`handeye.validation.noise_of`);
    else the defaults."""
    given = [f"--{k.replace('_', '-')} {getattr(args, k)}" for k in DEFAULT_NOISE_ARGS
             if getattr(args, k, None) is not None]
    if given:
        rest = "" if len(given) == len(DEFAULT_NOISE_ARGS) else " (the defaults for the others)"
        return _noise(args), f"given on the command line: {', '.join(given)}{rest}"
    default = "the default noise (" + ", ".join(f"--{k.replace('_', '-')} {v}" for k, v in DEFAULT_NOISE_ARGS.items())
    path = getattr(args, "calibration", None)
    if not path:
        return _noise(args), default + ")"
    from pathlib import Path

    from ..io import load_calibration, read_result
    from ..io.easy_handeye import is_easy_handeye
    from ..io.poses import load_structured
    from ..validation import noise_of

    p = Path(path)
    if p.is_file() and p.suffix.lower() in (".yaml", ".yml") and is_easy_handeye(load_structured(p)):
        return _noise(args), default + f"): {path} is an easy_handeye calibration, which records no noise"
    read_result(path)                              # a bad file is named here, as --calibration
    try:
        noise, how = noise_of(load_calibration(path))
        noise.check_sampling("the calibration's noise")
    except HandEyeError as e:
        return _noise(args), default + f"): {path} gives no noise to assume ({e})"
    return noise, f"{how}, from {path}"


def _noise_line(noise, source: str) -> str:
    """One line naming the assumed noise, per axis in degrees and millimetres, and its source."""
    d = noise.to_dict()

    def axes(key):
        v = [f"{float(x):.4g}" for x in d.get(key, [0.0, 0.0, 0.0])]
        return v[0] if len(set(v)) == 1 else ",".join(v)

    return (f"noise assumed (1 sigma): robot {axes('robot_rot_deg')} deg / {axes('robot_trans_mm')} mm, sensor "
            f"{axes('sensor_rot_deg')} deg / {axes('sensor_trans_mm')} mm; {source}")
