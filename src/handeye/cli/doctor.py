"""``handeye doctor``: the conventions doctor."""

from __future__ import annotations

from ._inputs import _load_inputs
from ._options import _add_inputs, _add_quiet


def _add_doctor(d) -> None:
    d.description = ("Try the alternative conventions against the data and say in plain words what "
                     "the data indicate. Never changes the input. Exit code 0 when the data agree with "
                     "the conventions as given, 1 when a problem is printed.")
    _add_inputs(d, solve=False)
    _add_quiet(d, "print nothing but errors and the verdict (one line)")
    d.set_defaults(func=_run_doctor)


def _run_doctor(args) -> int:
    from ..doctor import diagnose

    loaded = _load_inputs(args)
    G, C = loaded.base_T_gripper, loaded.cam_T_target
    rep = diagnose(G, C, setup=args.setup.replace("-", "_"), inverted_robot=args.invert_robot,
                   inverted_sensor=args.invert_sensor)
    if args.quiet:
        print("doctor: the data agree with the conventions as given" if rep.ok else
              "doctor: a problem was found (run without -q for what and how to fix it)")
    else:
        print(rep.text())
    return 0 if rep.ok else 1          # a problem printed is a failed check
