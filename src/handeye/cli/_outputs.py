"""Writing the commands' outputs: result files, reports, exports (withheld for an implausible
result unless ``--force``), frame names and the camera-frame composition."""

from __future__ import annotations

import sys
import warnings

from ..errors import HandEyeError
from . import EXIT_IMPLAUSIBLE
from ._flags import cli_words


#: ``-o -``: the value of an output option that means "print it on stdout".
STDOUT = "-"
#: The documents a command prints on stdout for ``-o -`` (JSON, or a plan's CSV), queued by the
#: writers below and printed by :func:`handeye.cli.main` once the command has finished; its other
#: output goes to stderr meanwhile, so that stdout holds the document alone.
STDOUT_DOCUMENTS: list = []


def _to_stdout(text: str) -> None:
    STDOUT_DOCUMENTS.append(text)


def _json(data: dict) -> str:
    from ..io.results import dump

    return dump(data, "stdout.json")


def _implausible(data: dict) -> list:
    """The failed plausibility checks of a result dict (``diagnostics.implausible``)."""
    diag = data.get("diagnostics") if isinstance(data, dict) else None
    found = diag.get("implausible") if isinstance(diag, dict) else None
    return [f for f in found if isinstance(f, dict)] if isinstance(found, list) else []


def _gate_exports(data: dict, args) -> list:
    """The exports to write: none for an implausible result unless ``--force``."""
    exports = list(getattr(args, "export", []) or [])
    return exports if getattr(args, "force", False) or not _implausible(data) else []


def _implausible_exit(data: dict, args) -> int:
    """Exit status 3 with a note on stderr for an implausible result, else 0."""
    bad = _implausible(data)
    if not bad:
        return 0
    what = cli_words("; ".join(f"{b.get('check')}: {b.get('reason')}" for b in bad))
    if getattr(args, "export", None) and not getattr(args, "force", False):
        held = f" The exports ({', '.join(args.export)}) were NOT written; pass --force to write them anyway."
    elif getattr(args, "export", None):
        held = " --force: the exports were written anyway."
    else:
        held = ""
    print(f"handeye: implausible result (exit status {EXIT_IMPLAUSIBLE}): {what}. The result file and report, if "
          f"asked for, are written for diagnosis.{held}", file=sys.stderr)
    return EXIT_IMPLAUSIBLE


def _frame_names(args, extra: dict, setup: str) -> dict:
    """``extra`` with X's frame names from --parent-frame / --child-frame (checked as ROS names;
    a name the bag already gives cannot be changed: that would only rename a frame)."""
    from ..errors import OptionError
    from ..io.frames import check_frame_name

    names = dict(extra.get("frame_names") or {})
    for role, frame in names.items():       # the TF frames a bag was read with
        check_frame_name(frame, f"{'--robot-frames' if role in ('base', 'gripper') else '--sensor-frames'} "
                                f"(a frame of the bag)")
    roles = {"--parent-frame": "gripper" if setup == "eye_in_hand" else "base", "--child-frame": "cam"}
    for flag, value in (("--parent-frame", args.parent_frame), ("--child-frame", args.child_frame)):
        if value is None:
            continue
        check_frame_name(value, flag)
        role = roles[flag]
        if names.get(role, value) != value:
            raise OptionError(f"{flag} {value}: the bag names this frame {names[role]!r} (from --robot-frames/"
                              "--sensor-frames); to export to another camera frame use --camera-frame")
        names[role] = value
    return {**extra, "frame_names": names} if names else extra


def _camera_frame(args, data: dict):
    """``data`` with the --camera-frame composition recorded, and the bag's TF tree (or None)."""
    from ..io.frames import parse_pose7, read_tf_tree, with_camera_frame

    bag = getattr(args, "bag", None)
    tf_exports = any(fmt in ("ros2-static", "launch", "urdf", "xacro") for fmt, _ in _export_specs(args))
    tree = read_tf_tree(bag) if bag and (tf_exports or (args.camera_frame and not args.camera_transform)) else None
    if args.camera_transform and not args.camera_frame:
        raise HandEyeError("--camera-transform goes with --camera-frame NAME")
    if args.camera_frame:
        optical = data["X"]["child_frame"]
        if args.camera_transform:
            T, source = parse_pose7(args.camera_transform, "--camera-transform"), "--camera-transform"
        elif args.camera_frame == optical:
            T, source = None, "the measured frame itself"      # X as it is (with_camera_frame)
        elif tree is not None:
            if optical == "cam":
                raise HandEyeError("--camera-frame: name the measured camera frame (--child-frame, or the parent "
                                   "of --sensor-frames) to look it up in the bag's /tf_static")
            T, source = tree.static_transform(args.camera_frame, optical), f"/tf_static of {bag}"
        else:
            raise HandEyeError(f"--camera-frame {args.camera_frame}: give the fixed {args.camera_frame}_T_{optical} "
                               "with --camera-transform x,y,z,qx,qy,qz,qw (or read it from --bag)")
        data = with_camera_frame(data, args.camera_frame, T, source=source)
    return data, tree


def _export_specs(args) -> list:
    from ..io.stations import parse_exports

    return parse_exports(getattr(args, "export", []) or [])


def _report_html(data: dict, path, thumbnails=()) -> str | None:
    """The HTML report page of ``data`` when a report path is asked for (rendered here: io only writes)."""
    if not path:
        return None
    from ..report import render_report

    return render_report(data, thumbnails=thumbnails)


def _write_outputs(data: dict, args, tree=None, *, protect, source=None, thumbnails=()) -> list:
    """write_outputs with the TF check's warnings printed on stderr; ``thumbnails`` go into the report."""
    from ..io import write_outputs

    report = getattr(args, "report", None)
    output, html = (None if args.output == STDOUT else args.output), _report_html(data, report, thumbnails)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        written = write_outputs(data, output=output, report=None if report == STDOUT else report, report_html=html,
                                exports=_gate_exports(data, args), protect=protect, source=source, tf_tree=tree)
    if STDOUT in (args.output, report):
        _to_stdout(_json(data) if args.output == STDOUT else html)
    for w in caught:
        print(f"handeye: warning: {cli_words(w.message, one_line=True)}", file=sys.stderr)
    return written


def _write_data(path, data: dict, protect=(), *, outputs=None) -> None:
    """A YAML/JSON report: written at once, or queued in ``outputs`` (:class:`handeye.io.atomic.Outputs`)."""
    from pathlib import Path

    from ..errors import InputFileError
    from ..io.atomic import Outputs
    from ..io.results import dump

    if str(path) == STDOUT:
        return _to_stdout(_json(data))
    if Path(path).suffix.lower() not in (".yaml", ".yml", ".json"):
        raise InputFileError(path, "unknown report file type; use .yaml, .yml or .json")
    out = outputs if outputs is not None else Outputs(protect=protect)
    out.add(path, dump(data, path))
    if outputs is None:
        out.commit()
