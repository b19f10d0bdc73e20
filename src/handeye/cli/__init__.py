"""The ``handeye`` command: parses arguments, calls the library, formats output.

One module per command group (``calibrate``, ``images``, ``doctor``, ``report``, ``export``,
``resolve``, ``methods``, ``sensitivity``, ``plan``, ``validation``: validate, compare, touch); shared option parsing in ``_options``,
input reading in ``_inputs``, output writing in ``_outputs``.

Exit codes (docs/errors.md): 0 success, 1 the data or a file is bad (one line on stderr says
what and where), 2 the command line is wrong, 70 internal error (a bug), 130 interrupted,
141 output pipe closed; 3 a result was computed but is implausible (written for
diagnosis, exports withheld unless ``--force``).
"""

from __future__ import annotations

import argparse
import importlib
import re
import sys

from ..errors import HandEyeError, UsageError
from ._flags import EscapedStream, cli_words, terminal_text
from ._parser import Parser

# Heavy modules (the solvers, SciPy's rotation stack, the readers) are imported inside the
# functions that use them, and a command's module is imported only when that command is built,
# so that ``handeye --help`` and ``--version`` stay quick.

#: Exit status of an implausible result (written for diagnosis, exports withheld unless --force).
EXIT_IMPLAUSIBLE = 3


#: The subcommands in the order ``handeye --help`` lists them: name -> (one-line help, builder).
#: A builder (``"module:function"`` in this package) adds the subcommand's arguments to its
#: parser; only the one that runs is imported and built.
COMMANDS = {
    "calibrate": ("solve for X from robot and sensor poses (files, a bag, or images)", "calibrate:_add_calibrate"),
    "doctor": ("check the inputs' conventions (inversions, units, setup, quaternion order, swapped files) "
               "against the data", "doctor:_add_doctor"),
    "report": ("write a self-contained HTML report of a result file", "report:_add_report"),
    "export": ("export a result to ROS 2, URDF/xacro, matrix or OpenCV formats", "export:_add_export"),
    "resolve": ("re-solve a saved result with another method or more stations", "resolve:_add_resolve"),
    "sensitivity": ("Monte Carlo noise sensitivity of X for recorded or planned poses",
                    "sensitivity:_add_sensitivity"),
    "plan": ("evaluate planned robot poses, choose the best k, or suggest the next pose", "plan:_add_plan"),
    "validate": ("test a result against new stations (files, a bag, or images): prediction errors vs its error bars",
                 "validation:_add_validate"),
    "compare": ("did the camera move? compare two results against both their uncertainties", "validation:_add_compare"),
    "touch": ("touch test: a point touched by the tool tip vs the same point seen by the camera", "validation:_add_touch"),
    "methods": ("list the registered solvers", "methods:_add_methods"),
    "completion": ("print a shell completion script (bash, zsh or fish)", "completion:_add_completion"),
}


def _builder(spec: str):
    """The builder function named by a ``COMMANDS`` entry ``"module:function"``."""
    module, _, function = spec.partition(":")
    return getattr(importlib.import_module(f"{__name__}.{module}"), function)


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The ``handeye`` argument parser.

    ``command=None`` builds every subcommand; otherwise only ``command`` gets its arguments
    (the others are listed with their help line), so that ``handeye --help`` imports nothing
    heavy: a builder imports what its choices need (the solver registry, the export formats).
    """
    from .. import __version__

    parser = Parser(prog="handeye", description="Robot hand-eye calibration.")
    parser.add_argument("--version", action="version", version=f"handeye {__version__}")
    parser.add_argument("--debug", action="store_true",
                        help="print the traceback of an internal error (may be given anywhere on the line)")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name, (help_line, build) in COMMANDS.items():
        p = sub.add_parser(name, help=help_line, description=help_line[0].upper() + help_line[1:] + ".")
        if command is None or name == command:
            _builder(build)(p)
    return parser


#: An argument that is a number or a comma-separated list of numbers beginning with a minus sign.
_NEGATIVE_VALUE = re.compile(r"^-\.?\d")


def _single_value_options(parser: argparse.ArgumentParser) -> set:
    """Option strings (in ``parser`` and its subcommands) that take exactly one value."""
    out = set()
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for p in action.choices.values():
                out |= _single_value_options(p)
        elif action.option_strings and action.nargs is None:
            out.update(action.option_strings)
    return out


def _join_negative_values(parser: argparse.ArgumentParser, argv: list) -> list:
    """``--bounds -1.2,0.5,...`` -> ``--bounds=-1.2,0.5,...``.

    argparse takes a value that starts with ``-`` for an option unless it is a plain negative
    number, so negative lists (``--bounds``, ``--X``) and exponents (``-1e-3``) would need ``=``.
    """
    options = _single_value_options(parser)
    out, k = [], 0
    while k < len(argv):
        a = argv[k]
        if a == "--":
            out += argv[k:]
            break
        if a in options and k + 1 < len(argv) and _NEGATIVE_VALUE.match(argv[k + 1]):
            out.append(f"{a}={argv[k + 1]}")
            k += 2
            continue
        out.append(a)
        k += 1
    return out


def _unrecognized(argv: list, extras: list) -> str:
    """The error for arguments argparse did not recognize; explains an unquoted glob."""
    from pathlib import Path

    files = [e for e in extras if not e.startswith("-")]
    if files and files == extras:
        # where the run of extra file names starts: right after an option's value?
        for k in range(2, len(argv)):
            if argv[k] == files[0] and argv[k - 2].startswith("-") and not argv[k - 1].startswith("-"):
                option, first = argv[k - 2], argv[k - 1]
                names = [first] + files
                suffixes = {Path(n).suffix for n in names}
                if len(suffixes) == 1 or all(Path(n).exists() for n in names):
                    parents = {str(Path(n).parent) for n in names}
                    folder = parents.pop() if len(parents) == 1 else "DIR"
                    pattern = ("" if folder == "." else folder + "/") + "*" + (suffixes.pop() if len(suffixes) == 1 else "")
                    return (f"{option} takes one value, but the shell passed {len(names)} file names ({first}, "
                            f"{files[0]}{', ...' if len(files) > 1 else ''}): an unquoted glob was expanded "
                            f"by the shell; quote it, e.g. {option} '{pattern}'")
                break
    return f"unrecognized arguments: {' '.join(extras)}"


def parse_args(argv=None) -> argparse.Namespace:
    """Parse a ``handeye`` command line (exits 2 with a message on a wrong one, like argparse)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser(next((a for a in argv if a in COMMANDS), ""))
    argv = _join_negative_values(parser, argv)
    args, extras = parser.parse_known_args(argv)
    if extras:
        commands = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
        sub = commands.choices.get(getattr(args, "command", None), parser)
        actions = next((a for a in sub._actions if isinstance(a, argparse._SubParsersAction)), None)
        if actions is not None and getattr(args, "plan_command", None) in actions.choices:
            sub = actions.choices[args.plan_command]        # plan evaluate|choose|next
        sub.error(_unrecognized(argv, extras))
    return args


#: Exit codes (docs/errors.md).
EXIT_OK, EXIT_DATA, EXIT_USAGE, EXIT_INTERNAL, EXIT_INTERRUPTED, EXIT_PIPE = 0, 1, 2, 70, 130, 141


def _run(args) -> int:
    """A command with ``-o -`` (or ``--report -``): its document alone on stdout, printed once the
    command has succeeded; what it prints meanwhile goes to stderr."""
    import contextlib

    from . import _outputs

    if getattr(args, "output", None) == getattr(args, "report", None) == "-":
        raise UsageError("-o - and --report - both ask for stdout: write one of them to a file")
    _outputs.STDOUT_DOCUMENTS.clear()
    with contextlib.redirect_stdout(sys.stderr):
        code = args.func(args)
    sys.stdout.write("".join(_outputs.STDOUT_DOCUMENTS))
    return code


def _silence_stdout() -> None:
    """After a closed pipe: point stdout at /dev/null so that the interpreter's final flush
    does not raise a second BrokenPipeError."""
    import os

    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError, AttributeError):
        pass


def _interrupted(e: BaseException) -> bool:
    """Whether ``e`` is, or was raised while handling, a KeyboardInterrupt (an extension that
    returns "a result with an exception set" raises SystemError from the interrupt)."""
    seen = set()
    while e is not None and id(e) not in seen:
        if isinstance(e, KeyboardInterrupt):
            return True
        seen.add(id(e))
        e = e.__cause__ or e.__context__
    return False


def main(argv=None) -> int:
    """Entry point of the ``handeye`` command; returns the exit code.

    Everything the command prints (errors, warnings, summaries, argparse's messages) goes through
    :class:`~handeye.cli._flags.EscapedStream`: control characters in names read from files
    (ESC, BEL, CR in a bag's frame names) are printed as escapes, and errors and warnings stay
    one line each.  See :func:`_main` for the exit codes.
    """
    streams = sys.stdout, sys.stderr
    sys.stdout, sys.stderr = (s if s is None or isinstance(s, EscapedStream) else EscapedStream(s) for s in streams)
    try:
        return _main(argv)
    finally:
        sys.stdout, sys.stderr = streams


def _line(text) -> str:
    """One line of the command's own messages (an error, a warning): no newline from a name."""
    return terminal_text(text, one_line=True)


def _main(argv=None) -> int:
    """The ``handeye`` command; returns the exit code.

    0 success; 1 bad data, a bad file or an impossible request (:class:`HandEyeError`, one line on
    stderr); 2 a wrong command line (argparse); 70 an internal error (a bug: one line asking for
    a report, the traceback with ``--debug``); 130 interrupted (Ctrl-C); 141 the output pipe was
    closed (``| head``: nothing more is printed).  See docs/errors.md.
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    cut = argv.index("--") if "--" in argv else len(argv)
    debug = "--debug" in argv[:cut]
    if debug:
        argv = [a for k, a in enumerate(argv) if not (a == "--debug" and k < cut)]
    try:
        args = parse_args(argv)
        code = _run(args) if "-" in (getattr(args, "output", None), getattr(args, "report", None)) else args.func(args)
        sys.stdout.flush()              # a closed pipe shows here, not at interpreter exit
        return code
    except UsageError as e:             # conflicting or incomplete options, like argparse's own errors
        print(f"handeye: error: {_line(cli_words(e))}", file=sys.stderr)
        return EXIT_USAGE
    except HandEyeError as e:
        print(f"handeye: error: {_line(cli_words(e))}", file=sys.stderr)
        return EXIT_DATA
    except KeyboardInterrupt:
        print("handeye: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:
        _silence_stdout()
        return EXIT_PIPE
    except MemoryError:
        print("handeye: error: out of memory (the input is too large for this machine)", file=sys.stderr)
        return EXIT_DATA
    except OSError as e:
        where = f"{e.filename}: " if e.filename else ""
        print(f"handeye: error: {_line(f'{where}{e.strerror or e}')}", file=sys.stderr)
        return EXIT_DATA
    except SystemExit:
        raise
    except Exception as e:  # noqa: BLE001 - the last line of defence
        if _interrupted(e):             # a C extension turned Ctrl-C into another error
            print("handeye: interrupted", file=sys.stderr)
            return EXIT_INTERRUPTED
        if debug:
            import traceback

            traceback.print_exc()
        msg = _line(" ".join(str(e).split())[:300])
        print(f"handeye: internal error ({type(e).__name__}: {msg}). This is a bug in handeye: please report it "
              "with the command line and, if you can, the input files"
              + ("." if debug else "; run again with --debug for the traceback."), file=sys.stderr)
        return EXIT_INTERNAL
if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
