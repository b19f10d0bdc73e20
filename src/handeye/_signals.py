"""Holding Ctrl-C (SIGINT) over a stretch of code that must not be cut in the middle.

Used around the numba kernels (:mod:`handeye.refinement._kernels`: numba's compiler swallows a
KeyboardInterrupt raised inside it) and around the renames that commit a set of outputs
(:mod:`handeye.io.atomic`: an interrupt there puts the previous files back).
"""

from __future__ import annotations

import contextlib
import signal
import threading


@contextlib.contextmanager
def interrupts_held():
    """Hold SIGINT for the block; yield the list of the interrupts held (the block may act on them
    and clear it), and deliver what remains to the previous handler after the block.

    Only in the main thread (where Python runs signal handlers), and only when SIGINT has a Python
    handler: an ignored or default SIGINT is left alone.
    """
    held: list = []
    if threading.current_thread() is not threading.main_thread():
        yield held
        return
    previous = signal.getsignal(signal.SIGINT)
    if not callable(previous):
        yield held
        return
    signal.signal(signal.SIGINT, lambda signum, frame: held.append(frame))
    try:
        yield held
    finally:
        signal.signal(signal.SIGINT, previous)
        if held:
            previous(signal.SIGINT, held[0])
