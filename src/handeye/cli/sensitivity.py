"""``handeye sensitivity``: Monte Carlo noise sensitivity and sweeps."""

from __future__ import annotations

from ..errors import HandEyeError
from ._inputs import _geometry
from ._noise import _assumed_noise, _noise_line
from ._options import _add_geometry_args, _add_reduced_study_args, _floats, _reduced_study, _seed
from ._outputs import _write_data


def _add_sensitivity(p) -> None:
    p.description = (
                    "Perturb the stations with the noise model, re-solve every trial, and report the "
                    "distribution of X errors (deg, mm, per axis), the stations' leave-one-out influence "
                    "and a first-order prediction.  Optional sweeps show the error versus noise level, "
                    "number of stations, motion angle, angle between axes, and camera-target distance.")
    _add_geometry_args(p, "robot poses base_T_gripper (recorded or planned)")
    _add_reduced_study_args(p, yaw=True)
    p.add_argument("--trials", type=int, default=1000, help="Monte Carlo trials (default 1000)")
    p.add_argument("--seed", type=_seed, default=0, help="random seed (default 0); the same seed gives the same result")
    p.add_argument("--no-influence", action="store_true", help="skip the leave-one-out influence")
    p.add_argument("--sweep", action="append", default=[], metavar="KIND=V1,V2,...",
                   help="sweep: noise=SCALES, stations=COUNTS, angle=DEGREES, axes=DEGREES, distance=METRES "
                        "(repeatable)")
    p.add_argument("--plot", metavar="FILE.png|FILE.svg",
                   help="plot each sweep to FILE_<kind>.png/.svg (needs matplotlib: pip install 'handeye[plot]')")
    p.add_argument("--output", "-o", metavar="FILE", help="write the report to FILE (.yaml, .yml or .json; - for JSON on stdout)")
    p.add_argument("--no-progress", action="store_true", help="never show a progress bar")
    p.add_argument("--quiet", "-q", action="store_true", help="print nothing but errors")
    p.set_defaults(func=_run_sensitivity)


def _run_sensitivity(args) -> int:
    from pathlib import Path

    from ..study import SWEEPS, sensitivity, sweep

    from ..io.atomic import Outputs

    noise, noise_source = _assumed_noise(args)
    reduced = _reduced_study(args)
    outputs = Outputs(protect=(args.robot, args.sensor, args.calibration))
    if args.output and args.output != "-":
        outputs.check(args.output)
    sweeps = []
    for spec in args.sweep:
        kind, _, vals = spec.partition("=")
        if kind not in SWEEPS or not vals:
            raise HandEyeError(f"--sweep {spec!r}: expected KIND=V1,V2,... with KIND one of {', '.join(SWEEPS)}")
        sweeps.append((kind, _floats(vals, f"--sweep {kind}", range(1, 1000))))
    if args.plot and Path(args.plot).suffix.lower() not in (".png", ".svg"):
        raise HandEyeError(f"--plot {args.plot}: the file name must end in .png or .svg")
    robot, sensor, X, Z = _geometry(args)
    setup = args.setup.replace("-", "_")
    progress = False if args.no_progress else None
    res = sensitivity(robot, sensor, noise=noise, X=X, Z=Z, setup=setup, method=args.method,
                      pairing=args.pairing, trials=args.trials, seed=args.seed,
                      influence=not args.no_influence, progress=progress, **reduced)
    data = res.to_dict()
    data["noise_source"] = noise_source
    texts = [res.summary(), _noise_line(noise, noise_source)]
    for kind, vals in sweeps:
        sw = sweep(kind, vals, noise=noise, base_T_gripper=robot if kind in ("noise", "stations") else None,
                   X=X, Z=Z, setup=setup, method=args.method, trials=args.trials, seed=args.seed,
                   n_stations=len(robot), progress=progress, **reduced)
        data.setdefault("sweeps", []).append(sw.to_dict())
        texts.append(sw.summary())
        if args.plot:
            path = Path(args.plot)
            out = path.with_name(f"{path.stem}_{kind}{path.suffix}")
            outputs.add(out, sw.plot_bytes(path.suffix.lower().lstrip(".")))
            texts.append(f"plot written to {out}")
    if args.output:
        _write_data(args.output, data, outputs=outputs)
        texts += [f"report written to {args.output}"] * (args.output != "-")
    outputs.commit()                 # the plots and the report together, or nothing
    if not args.quiet:
        print("\n".join(texts))
    return 0
