"""``python -m handeye`` and the ``handeye`` console script (``handeye.__main__:entry``)."""

import sys


def entry() -> None:
    """Import the command line and run it; an interrupt while it imports (numpy, OpenCV and numba
    take up to seconds) is an interrupt too: exit 130, as :func:`handeye.cli.run` ends one."""
    try:
        from .cli import run
    except KeyboardInterrupt:
        import os

        sys.stderr.write("handeye: interrupted\n")
        sys.stderr.flush()
        os._exit(130)
    run()


if __name__ == "__main__":
    entry()
