"""``python -m handeye`` and the ``handeye`` console script (``handeye.__main__:entry``)."""

import sys


def entry() -> None:
    """``sys.exit(handeye.cli.main())``, except that an interrupt ends at once with ``os._exit(130)``.

    An interrupt while the command line imports (numpy, OpenCV and numba take up to seconds) is
    one too.  After an interrupt nothing is left to write (every output was committed or not
    before ``main`` returned), and the interpreter's shutdown is not to be trusted: with a plain
    ``sys.exit(130)``, 2 of 20 interrupts in the first second still ended the process by SIGINT
    after "handeye: interrupted" was printed (CPython does so when it has recorded an unhandled
    KeyboardInterrupt, a flag an extension's nested ``PyRun_*`` call can set and nothing clears),
    and native libraries (numba's LLVM) may crash in their finalizers.
    """
    import os

    try:
        from .cli import EXIT_INTERRUPTED, main
    except KeyboardInterrupt:
        sys.stderr.write("handeye: interrupted\n")
        sys.stderr.flush()
        os._exit(130)
    code = main()
    if code == EXIT_INTERRUPTED:
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except (OSError, ValueError, AttributeError):
                pass
        os._exit(code)
    sys.exit(code)


if __name__ == "__main__":
    entry()
