"""No crash (issue 23, item 6): random calibrations each end in a result or a typed HandEyeError.

Every case is drawn from its own seed by a simulator written here (not :mod:`handeye.simulate`):

* 3-30 stations; eye-in-hand or eye-to-hand;
* one of three kinds: a 6-axis robot (``calibrate``), a SCARA that turns only about base z
  (``calibrate(dof=4, camera_z=<true value>)``), or a rig of 2-3 cameras (``calibrate_rig``;
  each camera misses a station now and then);
* noise drawn log-uniformly in 0.01-2 deg and 0.1-10 mm (rms per axis), split at random between
  robot and camera (a fifth of the cases all robot, a fifth all camera), the camera's depth
  noise 1-4 times its lateral noise.

Each case ends in one of: ``result`` (X, Z, the covariance and the noise sigmas finite, the
summary and the result dict written without error), ``typed`` (a :class:`handeye.errors.HandEyeError`),
``crash`` (any other exception), ``nan`` (a result with a non-finite number) or ``timeout`` (no
answer within ``--timeout`` seconds; each case runs in a worker process that is replaced when it
hangs).  The tally is printed; with ``--write`` it also replaces the ``fuzz_nocrash`` section of
docs/benchmarks.md.  A small fixed set of these cases runs in the test suite
(``tests/test_fuzz_nocrash.py``).

    PYTHONPATH=src python benchmarks/fuzz_nocrash.py --n 10000 --seed 0 --write
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import re
import sys
import time
import traceback
import warnings
from collections import Counter
from pathlib import Path

import numpy as np

KINDS = ("robot6", "scara4", "rig")


# --------------------------------------------------------------------------- the simulator


def _rot(rng, max_angle=np.pi):
    """A random rotation matrix with angle up to ``max_angle`` (axis-angle, Rodrigues)."""
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    a = rng.uniform(0.0, max_angle)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(a) * K + (1 - np.cos(a)) * K @ K


def _pose(R, t):
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, t
    return T


def _inv(T):
    return _pose(T[:3, :3].T, -T[:3, :3].T @ T[:3, 3])


def _rz(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _look_at(rng, dist):
    """``cam_T_target`` of a camera ``dist`` from a board's centre, looking at it from within
    60 deg of its normal, rolled at random (camera z along the optical axis, the board's z into
    the board, away from the camera)."""
    tilt = rng.uniform(0.0, np.radians(60.0))
    az = rng.uniform(0.0, 2 * np.pi)
    # camera position in the target frame: on the side the target's -z faces
    c = dist * np.array([np.sin(tilt) * np.cos(az), np.sin(tilt) * np.sin(az), -np.cos(tilt)])
    z = -c / np.linalg.norm(c)                       # optical axis, target frame
    up = rng.normal(size=3)
    x = np.cross(up, z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    target_T_cam = _pose(np.stack([x, y, z], 1), c + rng.normal(scale=0.02 * dist, size=3))
    return _inv(target_T_cam)


def _perturb(rng, T, rot_sigma, trans_sigma):
    """``T`` with its rotation turned by a small random rotation (sigma per axis, rad) on the
    right and its translation moved (sigma per axis, m)."""
    w = rng.normal(scale=rot_sigma, size=3)
    a = np.linalg.norm(w)
    if a > 0:
        K = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]]) / a
        dR = np.eye(3) + np.sin(a) * K + (1 - np.cos(a)) * K @ K
    else:
        dR = np.eye(3)
    return _pose(T[:3, :3] @ dR, T[:3, 3] + rng.normal(scale=trans_sigma, size=3))


def draw_case(seed: int) -> dict:
    """The case of ``seed``: its description and the inputs of the calibration."""
    rng = np.random.default_rng([int(seed), 23])
    kind = KINDS[int(rng.integers(len(KINDS)))]
    setup = ("eye_in_hand", "eye_to_hand")[int(rng.integers(2))]
    n = int(rng.integers(3, 31))
    rot_deg = float(np.exp(rng.uniform(np.log(0.01), np.log(2.0))))
    trans_mm = float(np.exp(rng.uniform(np.log(0.1), np.log(10.0))))
    # the robot's share of the variance: a fifth of the cases have no robot noise, a fifth no
    # camera noise (noise components whose estimates go to zero)
    share = float(rng.choice([0.0, 1.0, rng.uniform(0.0, 1.0)], p=[0.2, 0.2, 0.6]))
    depth = float(rng.uniform(1.0, 4.0))             # the camera's depth noise over its lateral noise
    sig = dict(robot=(np.radians(rot_deg) * np.sqrt(share), 1e-3 * trans_mm * np.sqrt(share)),
               sensor=(np.radians(rot_deg) * np.sqrt(1 - share), 1e-3 * trans_mm * np.sqrt(1 - share)))
    dist = float(rng.uniform(0.25, 1.5))
    ncam = int(rng.integers(2, 4)) if kind == "rig" else 1
    # the unknowns: a camera 2-20 cm from the flange (eye-in-hand) or 0.5-2 m from the base
    reach = rng.uniform(0.02, 0.2) if setup == "eye_in_hand" else rng.uniform(0.5, 2.0)
    if kind == "scara4":
        # a SCARA turns about base z only: the camera looks (roughly) down at a board on the table
        X = [_pose(_rot(rng, np.radians(20.0)) @ np.diag([1.0, -1.0, -1.0]), rng.normal(size=3) * reach / 2)]
        Z = _pose(_rz(rng.uniform(-np.pi, np.pi)) @ np.diag([1.0, -1.0, -1.0]),
                  np.r_[rng.uniform(0.3, 0.6), rng.uniform(-0.2, 0.2), -dist])
        G = []
        for _ in range(n):
            a = rng.uniform(-np.pi, np.pi)
            G.append(_pose(_rz(a), np.r_[rng.uniform(0.2, 0.7), rng.uniform(-0.3, 0.3), rng.uniform(-0.05, 0.05)]))
        G = np.array(G)
        if setup == "eye_in_hand":
            C = np.array([_inv(X[0]) @ _inv(g) @ Z for g in G])          # G X C = Z
        else:
            C = np.array([_inv(X[0]) @ g @ Z for g in G])                 # inv(G) X C = Z
        Cs = [C]
    else:
        X = [_pose(_rot(rng), rng.normal(size=3) * reach / np.sqrt(3)) for _ in range(ncam)]
        Cs = [np.array([_look_at(rng, dist) for _ in range(n)])]
        Z = _pose(_rot(rng), rng.normal(size=3) * 0.5)
        if setup == "eye_in_hand":
            G = np.array([Z @ _inv(c) @ _inv(X[0]) for c in Cs[0]])        # G X C = Z
            for k in range(1, ncam):                                       # G X_k C_k = Z
                Cs.append(np.array([_inv(X[k]) @ _inv(g) @ Z for g in G]))
        else:
            G = np.array([X[0] @ c @ _inv(Z) for c in Cs[0]])              # inv(G) X C = Z
            for k in range(1, ncam):
                Cs.append(np.array([_inv(X[k]) @ g @ Z for g in G]))
    Gn = np.array([_perturb(rng, g, *sig["robot"]) for g in G])
    sensor_trans = sig["sensor"][1] * np.array([1.0, 1.0, depth]) / np.sqrt((2 + depth**2) / 3)
    Cn = [np.array([_perturb(rng, c, sig["sensor"][0], sensor_trans) for c in Ck]) for Ck in Cs]
    case = {"seed": int(seed), "kind": kind, "setup": setup, "n": n, "rot_deg": rot_deg, "trans_mm": trans_mm,
            "G": Gn}
    if kind == "rig":
        obs = {}
        for k, Ck in enumerate(Cn):
            Ck = Ck.copy()
            if k > 0:
                Ck[rng.uniform(size=n) < 0.15] = np.nan            # this camera missed these stations
            obs[f"cam{k}"] = Ck
        case["C"] = obs
    else:
        case["C"] = Cn[0]
    if kind == "scara4":
        case["camera_z"] = float(X[0][2, 3])
    return case


# --------------------------------------------------------------------------- one case


def _finite(*arrays) -> bool:
    return all(a is None or np.all(np.isfinite(np.asarray(a, float))) for a in arrays)


def _sigmas_finite(noise) -> bool:
    sig = (noise or {}).get("sigmas", {}) if isinstance(noise, dict) else {}
    return all(v is None or np.isfinite(v) for v in sig.values())


def run_case(case: dict) -> tuple[str, str]:
    """``(outcome, detail)`` of one case (module docstring)."""
    import handeye
    from handeye.errors import HandEyeError

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            with np.errstate(all="warn"):
                if case["kind"] == "rig":
                    res = handeye.calibrate_rig(case["G"], case["C"], setup=case["setup"])
                    ok = (_finite(*res.X.values(), *res.Z.values(), res.covariance) and _sigmas_finite(res.noise))
                else:
                    extra = {"dof": 4, "camera_z": case["camera_z"]} if case["kind"] == "scara4" else {}
                    res = handeye.calibrate(case["G"], case["C"], setup=case["setup"], **extra)
                    ok = (_finite(res.X, res.Z, res.covariance) and _sigmas_finite(res.noise)
                          and res.covariance is not None)
                    res.to_dict()
                text = res.summary()
        if not ok:
            return "nan", "a non-finite X, Z, covariance or noise sigma"
        if re.search(r"\b(nan|inf)\b", text.lower()):
            return "nan", "'nan' in the summary"
        return "result", ""
    except HandEyeError as e:
        return "typed", type(e).__name__
    except Exception as e:                                         # noqa: BLE001 (the point of the fuzz)
        tb = traceback.extract_tb(e.__traceback__)
        where = next((f"{Path(f.filename).name}:{f.lineno}" for f in reversed(tb) if "handeye" in f.filename), "?")
        return "crash", f"{type(e).__name__} at {where}: {str(e)[:120]}"


def _worker(conn):
    while True:
        seed = conn.recv()
        if seed is None:
            return
        conn.send(run_case(draw_case(seed)))


class Runner:
    """Cases in a worker process, each with a timeout; a worker that hangs is replaced."""

    def __init__(self, timeout: float):
        self.timeout = timeout
        self.ctx = mp.get_context("fork")
        self._start()

    def _start(self):
        self.conn, child = self.ctx.Pipe()
        self.proc = self.ctx.Process(target=_worker, args=(child,), daemon=True)
        self.proc.start()

    def run(self, seed: int) -> tuple[str, str]:
        self.conn.send(seed)
        if self.conn.poll(self.timeout):
            try:
                return self.conn.recv()
            except EOFError:
                pass
            self.proc.join(1.0)
            self._start()
            return "crash", f"worker died (exit code {self.proc.exitcode})"
        self.proc.kill()
        self.proc.join()
        self._start()
        return "timeout", f"no answer in {self.timeout:g} s"

    def close(self):
        try:
            self.conn.send(None)
        except (BrokenPipeError, OSError):
            pass
        self.proc.join(5.0)


def tally(n: int, seed: int, timeout: float, progress: bool = True, max_minutes: float | None = None) -> dict:
    """Run cases ``seed .. seed + n - 1`` (fewer when ``max_minutes`` runs out: ``done`` says how many)."""
    runner = Runner(timeout)
    counts, typed, problems = Counter(), Counter(), []
    per_kind = {k: Counter() for k in KINDS}
    t0 = time.time()
    done = 0
    try:
        for i in range(n):
            if max_minutes is not None and time.time() - t0 > 60.0 * max_minutes:
                break
            s = seed + i
            case = draw_case(s)
            out, detail = runner.run(s)
            counts[out] += 1
            per_kind[case["kind"]][out] += 1
            if out == "typed":
                typed[detail] += 1
            elif out != "result":
                problems.append({"seed": s, "kind": case["kind"], "setup": case["setup"], "n": case["n"],
                                 "outcome": out, "detail": detail})
                if progress:
                    print(f"  seed {s}: {out}: {detail}", flush=True)
            done = i + 1
            if progress and (i + 1) % 100 == 0:
                print(f"{i + 1}/{n} cases, {time.time() - t0:.0f} s: {dict(counts)}", flush=True)
    finally:
        runner.close()
    return {"n": n, "done": done, "seed": seed, "counts": counts, "typed": typed, "per_kind": per_kind,
            "problems": problems, "seconds": time.time() - t0}


def report(t: dict) -> str:
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from _report import machine, table

    outcomes = ("result", "typed", "crash", "nan", "timeout")
    rows = [[k] + [t["per_kind"][k][o] for o in outcomes] for k in KINDS]
    rows.append(["all"] + [t["counts"][o] for o in outcomes])
    lines = ["## No crash: random calibrations (`benchmarks/fuzz_nocrash.py`)", "",
             f"{machine()}; `--n {t['n']} --seed {t['seed']}`"
             + (f" (stopped by `--max-minutes` after {t['done']} cases)" if t["done"] < t["n"] else "")
             + f", {t['done']} cases in {t['seconds']:.0f} s.  3-30 stations, eye-in-hand "
             "and eye-to-hand, noise 0.01-2 deg and 0.1-10 mm (log-uniform, split at random between robot and "
             "camera, a fifth all robot, a fifth all camera; camera depth noise 1-4 x lateral); `robot6`: `calibrate`, `scara4`: `calibrate(dof=4, camera_z=...)`, `rig`: `calibrate_rig` "
             "with 2-3 cameras. Simulator written in the script, not `handeye.simulate`.", "",
             table(["kind", *outcomes], rows), ""]
    if t["typed"]:
        lines += ["Typed errors: " + ", ".join(f"{k} {v}" for k, v in t["typed"].most_common()) + ".", ""]
    if t["problems"]:
        lines += ["Cases that did not end in a result or a typed error:", ""]
        lines += [f"- seed {p['seed']} ({p['kind']}, {p['setup']}, {p['n']} stations): {p['outcome']}: "
                  f"{p['detail']}" for p in t["problems"][:20]]
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=10000, help="number of random cases (default 10000)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the first case; case i uses seed + i")
    ap.add_argument("--timeout", type=float, default=120.0, help="seconds per case before it counts as a hang")
    ap.add_argument("--max-minutes", type=float, default=None,
                    help="stop after this many minutes; the tally says how many cases ran")
    ap.add_argument("--write", action="store_true", help="write the tally into docs/benchmarks.md")
    ap.add_argument("--quiet", action="store_true", help="print only the final tally")
    a = ap.parse_args(argv)
    t = tally(a.n, a.seed, a.timeout, progress=not a.quiet, max_minutes=a.max_minutes)
    text = report(t)
    print(text)
    if a.write:
        from _report import write_section

        write_section("fuzz_nocrash", text)
    bad = sum(t["counts"][o] for o in ("crash", "nan", "timeout"))
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
