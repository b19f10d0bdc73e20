"""argparse with short errors: the one error line and a hint instead of the usage."""

from __future__ import annotations

import argparse
import re


class Parser(argparse.ArgumentParser):
    """argparse with a short error: the one error line and a hint (``did you mean --robot?``, the
    command's ``--help``) instead of the usage, which buries the error under two dozen lines."""

    def error(self, message: str):
        from . import EXIT_USAGE

        self.exit(EXIT_USAGE, f"{self.prog}: error: {message}\n{self.prog}: {_hint(self, message)}\n")


def _hint(parser: argparse.ArgumentParser, message: str) -> str:
    """``did you mean --robot?`` for a mistyped option or choice (difflib), then where the help is."""
    import difflib

    guess = None
    m = re.search(r"invalid choice: '([^']*)' \(choose from (.*)\)", message)
    if m:
        choices = [c.strip().strip("'") for c in m.group(2).split(",")]
        guess = next(iter(difflib.get_close_matches(m.group(1), choices, n=1, cutoff=0.5)), None)
    elif message.startswith("unrecognized arguments: "):
        options = [o for o in parser._option_string_actions if o.startswith("--")]
        for word in message.split()[2:]:
            if word.startswith("-"):
                guess = next(iter(difflib.get_close_matches(word.split("=")[0], options, n=1, cutoff=0.6)), None)
                if guess:
                    break
    see = f"see '{parser.prog} --help'"
    return f"did you mean {guess}? {see}" if guess else see
