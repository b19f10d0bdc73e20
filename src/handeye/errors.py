"""Typed errors and warnings.

Every error says what is wrong and where (which pose, which motion, which file and line) and,
where it can, what to do about it.  Errors derive from :class:`HandEyeError`, itself a
``ValueError``, so ``except ValueError`` keeps working for callers that do not care; an error that
replaced a built-in ``TypeError`` keeps it as a second base (:class:`ArgumentTypeError`).  The
library raises no other exception type on purpose.

:func:`interrupts_held` holds Ctrl-C (a ``KeyboardInterrupt``) over a stretch of code that must not
be cut in the middle: the numba kernels (:mod:`handeye.refinement._kernels`; numba's compiler
swallows a KeyboardInterrupt raised inside it) and the renames that commit a set of outputs
(:mod:`handeye.io.atomic`; an interrupt there puts the previous files back).
"""

from __future__ import annotations

import contextlib
import signal
import threading


class HandEyeError(ValueError):
    """Base class of every error raised by handeye on bad or insufficient data."""


class PoseError(HandEyeError):
    """A pose in a stack is not a valid rigid transform.

    Attributes
    ----------
    name : str
        The stack the pose belongs to (e.g. ``"base_T_gripper"``).
    index : int or tuple or None
        Index of the offending pose in that stack (a tuple for batched stacks).
    defect : str
        What is wrong with it.
    """

    def __init__(self, name: str, index, defect: str):
        self.name, self.index, self.defect = name, index, defect
        where = f"{name}[{index}]" if index is not None else name
        super().__init__(f"{where}: {defect}")


class DegenerateMotionError(HandEyeError):
    """The motions cannot determine X uniquely (Zhuang & Roth 1991, Lemma 2 / Theorem 1).

    Attributes
    ----------
    condition : str
        Short name of the failed condition (``"too_few_motions"``, ``"no_rotation"``,
        ``"parallel_axes"``).
    unobservable_axis : ndarray or None
        For parallel axes: the common rotation axis in the robot frame; the rotation of X
        about it and the translation of X along it are not determined by the data.
    """

    def __init__(self, message: str, condition: str, unobservable_axis=None):
        self.condition = condition
        self.unobservable_axis = unobservable_axis
        super().__init__(message)


class AmbiguousSolutionError(HandEyeError):
    """The data admit more than one X exactly (or within noise).

    Raised when the rotating motions are half-turns about axes that leave X's rotation open (two
    coplanar half-turns, as in Zhuang & Roth's Table I): a rotation matrix at 180 degrees does
    not carry the sign of its axis, so X' = X Rot(n, pi) fits the rotations as well as X, and the
    translations do not tell the candidates apart within the noise the data show.
    ``candidates`` holds the two best-fitting solutions as 4x4 arrays.
    """

    def __init__(self, message: str, candidates):
        self.candidates = candidates
        super().__init__(message)


class SolverError(HandEyeError):
    """A solver's own documented restriction was violated, or it could not produce a rotation."""


class UsageError(HandEyeError):
    """The options given conflict or are incomplete: the command line (or the call) is wrong.

    The ``handeye`` command exits with code 2 on it, as argparse does for its own usage errors.
    """


class OptionError(HandEyeError):
    """An argument or option has a value handeye does not know: an unknown method, an unknown
    noise key, an invalid frame name...  The message names the option and the accepted values."""


class ArrayError(HandEyeError):
    """An array argument that is not a pose stack (those raise :class:`PoseError`) has the wrong
    shape or an invalid entry, e.g. a zero rotation axis; the message names the argument and index."""


class ArgumentTypeError(HandEyeError, TypeError):
    """An argument of a type handeye does not take (a programming error in the call); also a
    ``TypeError``, so callers catching that keep working."""


class InputFileError(HandEyeError):
    """A file could not be read as poses; names the file and, where known, the line."""

    def __init__(self, path, message: str, line: int | None = None):
        self.path, self.line = str(path), line
        where = f"{path}:{line}" if line is not None else f"{path}"
        super().__init__(f"{where}: {message}")


class HandEyeWarning(UserWarning):
    """Base class of handeye's warnings (near-degenerate data, weak observability...)."""


class NearDegenerateWarning(HandEyeWarning):
    """The motions determine X, but poorly: noise is strongly amplified."""


class FrameWarning(HandEyeWarning):
    """An export would break the TF tree it is published into (e.g. a frame with two parents)."""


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
