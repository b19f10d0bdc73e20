"""``handeye plan evaluate|choose|next``: motion planning."""

from __future__ import annotations

import argparse

from ..errors import UsageError
from ._inputs import _geometry, _read_calibration
from ._noise import _assumed_noise, _noise_line
from ._options import (
    SETUPS,
    _add_geometry_args,
    _add_noise_args,
    _add_quiet,
    _add_reduced_study_args,
    _floats,
    _method_names,
    _pose_arg,
    _reduced_study,
    _seed,
    _setup_arg,
)
from ._outputs import _to_stdout, _write_data


def _add_candidate_args(p) -> None:
    p.add_argument("--candidates", metavar="FILE", help="candidate robot poses base_T_gripper (any pose file format)")
    p.add_argument("--generate", type=int, metavar="N", help="generate N candidates inside --bounds instead")
    p.add_argument("--bounds", metavar="xmin,xmax,ymin,ymax,zmin,zmax",
                   help="workspace bounds on the gripper position, base frame, metres; candidates outside are never chosen")
    p.add_argument("--cone", type=float, default=45.0, metavar="DEG", help="target visibility cone half-angle (default 45)")
    p.add_argument("--distance", default="0.3,0.7", metavar="MIN,MAX", help="camera-target distance range, m (default 0.3,0.7)")
    p.add_argument("--roll", type=float, default=180.0, metavar="DEG", help="camera roll range +-DEG (default 180)")
    p.add_argument("--seed", type=_seed, default=0, help="seed of the candidate generator (default 0)")
    p.add_argument("--criterion", default="A", choices=["A", "D"],
                   help="A: expected squared error of X (default); D: log det of its covariance")
    p.add_argument("--dof", type=int, default=6, choices=[6, 4],
                   help="4: a robot that turns the tool about one axis only (SCARA, palletizer): generated candidates "
                        "are its poses (tool down, turned about the vertical), X's z is left to --camera-z when "
                        "calibrating (docs/reduced.md)")
    p.add_argument("--refine", type=int, default=2, metavar="PASSES",
                   help="solver-aware exchange passes after the ML design (default 2; 0 is fastest)")
    p.add_argument("--output", "-o", required=True, metavar="FILE.csv",
                   help="write the chosen robot poses here (CSV x,y,z,qx,qy,qz,qw, base_T_gripper, metres; - for stdout)")
    p.add_argument("--report", metavar="FILE", help="also write the plan report (.yaml, .yml or .json; - for JSON on "
                   "stdout)")


def _candidates(args, X, Z, setup):
    from ..io import read_poses
    from ..plan import check_bounds, generate_candidates

    bounds = check_bounds(_floats(args.bounds, "--bounds", (6,))) if args.bounds else None
    if (args.candidates is None) == (args.generate is None):
        raise UsageError("give exactly one of --candidates FILE or --generate N")
    if args.candidates:
        return read_poses(args.candidates, units=args.units, name="candidates").poses, bounds
    if bounds is None:
        raise UsageError("--generate needs --bounds xmin,xmax,ymin,ymax,zmin,zmax (metres, base frame)")
    cand = generate_candidates(args.generate, X=X, Z=Z, bounds=bounds, setup=setup, cone_deg=args.cone,
                               distance=_floats(args.distance, "--distance", (2,)), roll_deg=args.roll,
                               seed=args.seed, dof=args.dof)
    return cand, bounds


def _add_plan(p) -> None:
    p.description = "Motion planning before (or while) data are collected."
    psub = p.add_subparsers(dest="plan_command", required=True, metavar="ACTION")
    e = psub.add_parser("evaluate", help="predicted accuracy, Lemma 2 degeneracy and per-axis observability of a plan")
    _add_geometry_args(e, "planned robot poses base_T_gripper")
    _add_reduced_study_args(e)
    e.add_argument("--output", "-o", metavar="FILE", help="write the evaluation to FILE (.yaml, .yml or .json; - for "
                   "JSON on stdout)")
    _add_quiet(e)
    e.set_defaults(func=_run_plan_evaluate)
    c = psub.add_parser("choose", help="choose the k candidate poses that minimize the predicted error of X")
    c.add_argument("-k", type=int, required=True, help="number of poses to choose")
    c.add_argument("--robot", help=argparse.SUPPRESS)
    c.add_argument("--sensor", help=argparse.SUPPRESS)
    c.add_argument("--setup", required=True, type=_setup_arg, choices=SETUPS)
    c.add_argument("--units", choices=["m", "mm"], default=None, help="units of the candidate file's translations")
    c.add_argument("--calibration", metavar="FILE", help="assumed X and Z from a 'handeye calibrate' result file")
    c.add_argument("--X", dest="X", metavar="x,y,z,qx,qy,qz,qw", help="assumed X (metres)")
    c.add_argument("--Z", dest="Z", metavar="x,y,z,qx,qy,qz,qw", help="assumed Z, the target placement (metres)")
    c.add_argument("--method", default="zhuang_roth", choices=_method_names())
    c.add_argument("--pairing", default="auto", choices=["auto", "all", "consecutive", "reference", "strided"])
    _add_noise_args(c)
    _add_candidate_args(c)
    _add_quiet(c)
    c.set_defaults(func=_run_plan_choose)
    n = psub.add_parser("next", help="suggest the next best pose to add to the recorded stations")
    _add_geometry_args(n, "recorded robot poses base_T_gripper")
    _add_candidate_args(n)
    _add_reduced_study_args(n, dof=False)
    _add_quiet(n)
    n.set_defaults(func=_run_plan_next)


def _run_plan_evaluate(args) -> int:
    from ..plan import evaluate_plan

    noise, noise_source = _assumed_noise(args)
    dof = _reduced_study(args).get("dof", 6)
    robot, _, X, Z = _geometry(args)
    ev = evaluate_plan(robot, X=X, Z=Z, noise=noise, setup=args.setup.replace("-", "_"),
                       method=args.method, pairing=args.pairing, dof=dof)
    if args.output:
        _write_data(args.output, {**ev.to_dict(), "noise": noise.to_dict(), "noise_source": noise_source},
                    protect=(args.robot, args.sensor, args.calibration))
    if not args.quiet:
        print(ev.summary())
        print(_noise_line(noise, noise_source))
    return 0


def _run_plan_choose(args, recorded=None) -> int:
    from ..io.atomic import Outputs
    from ..plan import choose_poses, next_best_pose, robot_poses_csv

    outputs = Outputs(protect=(args.robot, args.sensor, args.calibration, args.candidates))
    for path in (args.output, args.report):
        if path and path != "-":
            outputs.check(path)         # a bad output path fails before the search, not after

    noise, noise_source = _assumed_noise(args)
    setup = args.setup.replace("-", "_")
    if recorded is None:
        X = Z = None
        if args.calibration:
            X, Z = _read_calibration(args.calibration, args.setup)
        X = _pose_arg(args.X, "--X") if args.X else X
        Z = _pose_arg(args.Z, "--Z") if args.Z else Z
        if X is None or Z is None:
            raise UsageError("give --calibration FILE or both --X and --Z (assumed hand-eye transform and target placement)")
    else:
        recorded, X, Z = recorded
    cand, bounds = _candidates(args, X, Z, setup)
    if recorded is None:
        ch = choose_poses(cand, args.k, X=X, Z=Z, noise=noise, setup=setup, bounds=bounds,
                          criterion=args.criterion, exchange_passes=args.refine, method=args.method, pairing=args.pairing,
                          dof=args.dof)
    else:
        ch = next_best_pose(recorded, cand, X=X, Z=Z, noise=noise, setup=setup, bounds=bounds,
                            criterion=args.criterion, method=args.method, pairing=args.pairing, dof=args.dof)
    if args.output == "-":
        _to_stdout(robot_poses_csv(ch.base_T_gripper))
    else:
        outputs.add(args.output, robot_poses_csv(ch.base_T_gripper))
    if args.report:
        _write_data(args.report, {**ch.to_dict(), "noise": noise.to_dict(), "noise_source": noise_source},
                    outputs=outputs)
    outputs.commit()                 # the poses and the plan report together, or nothing
    if not args.quiet:
        print(ch.summary())
        print(_noise_line(noise, noise_source))
        if args.output != "-":
            print(f"chosen poses written to {args.output}")
    return 0


def _run_plan_next(args) -> int:
    _reduced_study(args)                   # refuses --camera-z without --dof 4, and 6-DOF solver options
    robot, _, X, Z = _geometry(args)
    return _run_plan_choose(args, recorded=(robot, X, Z))
