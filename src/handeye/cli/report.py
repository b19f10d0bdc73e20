"""``handeye report``: an HTML report of a result file."""

from __future__ import annotations

from ..errors import HandEyeError


def _add_report(r) -> None:
    r.add_argument("result", help="result file (.yaml/.json) written by calibrate -o")
    r.add_argument("--output", "-o", required=True, metavar="FILE", help="HTML file to write (- for stdout)")
    r.add_argument("--sensitivity", metavar="FILE", help="include a 'handeye sensitivity -o' result")
    r.add_argument("--plan", metavar="FILE", help="include a 'handeye plan ... --report' result")
    r.add_argument("--quiet", "-q", action="store_true", help="print nothing but errors")
    r.set_defaults(func=_run_report)


def _run_report(args) -> int:
    from pathlib import Path

    from ..io import read_result, write_outputs
    from ..io.poses import load_structured
    from ._outputs import _report_html

    data = read_result(args.result)
    for key, path in (("sensitivity", args.sensitivity), ("plan", args.plan)):
        if path:
            if not Path(path).is_file():
                raise HandEyeError(f"{path}: no such file (--{key} takes the YAML/JSON written by 'handeye {key} -o')")
            section = load_structured(Path(path))
            if not isinstance(section, dict):
                raise HandEyeError(f"{path}: not a handeye {key} file (expected a mapping)")
            data[key] = section
    if args.output == "-":
        from ._outputs import _to_stdout

        _to_stdout(_report_html(data, args.output))
        return 0
    write_outputs(data, report=args.output, report_html=_report_html(data, args.output),
                  protect=[args.result, args.sensitivity, args.plan], source=args.result)
    if not args.quiet:
        print(f"written: {args.output}")
    return 0
