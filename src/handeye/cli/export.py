"""``handeye export``: a result to ROS 2, URDF/xacro, matrix or OpenCV formats."""

from __future__ import annotations

import sys
import warnings

from ..errors import HandEyeError
from . import EXIT_IMPLAUSIBLE
from ._flags import cli_words
from ._options import _add_camera_frame
from ._outputs import _camera_frame, _implausible


def _add_export(e) -> None:
    from ..io import FORMATS

    e.add_argument("result", help="result file (.yaml/.json)")
    e.add_argument("--output", "-o", required=True, metavar="FILE", help="the file to write (- for stdout)")
    e.add_argument("--format", "-f", choices=FORMATS, help="default: from the output file name (json for -o -)")
    e.add_argument("--which", choices=["X", "Z"], default="X", help="transform to export (default X)")
    e.add_argument("--parent-frame", metavar="NAME", help="parent frame name (default: from the result)")
    e.add_argument("--child-frame", metavar="NAME", help="child frame name (default: from the result); a frame the "
                   "result names cannot be renamed: use --camera-frame to export to another camera frame")
    _add_camera_frame(e)
    e.add_argument("--bag", metavar="BAG", help="the bag whose TF tree the export joins: the --camera-frame "
                   "transform is read from its /tf_static, and a frame that would get two parents is warned about")
    e.add_argument("--force", action="store_true",
                   help=f"export even an implausible result (one whose calibrate exit status was {EXIT_IMPLAUSIBLE})")
    e.add_argument("--quiet", "-q", action="store_true", help="print nothing but errors and warnings")
    e.set_defaults(func=_run_export)


def _run_export(args) -> int:
    from ..io import read_result
    from ..io.exports import export_text, format_from_path, write_export
    from .rig import _export_rig

    code = _export_rig(args)                # a rig result: every camera's X
    if code is not None:
        return code
    data = read_result(args.result)
    fmt = args.format or ("json" if args.output == "-" else format_from_path(args.output))
    if _implausible(data) and not args.force:
        bad = "; ".join(f"{b.get('check')}: {b.get('reason')}" for b in _implausible(data))
        print(f"handeye: {args.result} holds an implausible result ({bad}); not exported (exit status "
              f"{EXIT_IMPLAUSIBLE}); pass --force to export it anyway", file=sys.stderr)
        return EXIT_IMPLAUSIBLE
    if args.camera_frame and args.which != "X":
        raise HandEyeError("--camera-frame applies to X (the camera is X's child frame), not to --which Z")
    args.export = [f"{fmt}:{args.output}"]
    data, tree = _camera_frame(args, data)
    for flag, value in (("--parent-frame", args.parent_frame), ("--child-frame", args.child_frame)):
        if value is not None:
            from ..io.frames import check_frame_name

            check_frame_name(value, flag)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        if args.output == "-":
            from ._outputs import _to_stdout

            _to_stdout(export_text(data, fmt, which=args.which, parent=args.parent_frame, child=args.child_frame,
                                   source=args.result))
        else:
            write_export(data, args.output, fmt, which=args.which, parent=args.parent_frame, child=args.child_frame,
                         protect=[args.result, args.bag], source=args.result)
        if tree is not None and fmt in ("ros2-static", "launch", "urdf", "xacro") and args.which == "X":
            from ..io.stations import tf_conflicts

            for m in tf_conflicts(data, tree):
                print(f"handeye: warning: {cli_words(m, one_line=True)}", file=sys.stderr)
    for w in caught:
        print(f"handeye: warning: {cli_words(w.message, one_line=True)}", file=sys.stderr)
    if not args.quiet and args.output != "-":
        print(f"written: {args.output} ({fmt}, {args.which})")
    return 0
