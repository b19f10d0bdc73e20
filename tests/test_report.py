"""The HTML report: self-contained, offline, and rendered by a real headless Chromium."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess

import numpy as np
import pytest

from conftest import seeded, shifted

from handeye import calibrate, simulate
from handeye.io import result_dict
from handeye.report import render_report, write_report

#: Noise of the sensitivity and plan studies in the report tests.
STUDY_NOISE = {"robot_rot_deg": 0.02, "robot_trans_mm": 0.1, "sensor_rot_deg": 0.1, "sensor_trans_mm": [0.3, 0.3, 1.5]}
K_PLAN = 6
TRIALS = 400


def _studies(st, cal):
    """A real sensitivity study (with a sweep) and a real plan for the calibration's X and Z."""
    from handeye.plan import choose_poses, generate_candidates
    from handeye.study import NoiseModel, sensitivity, sweep

    noise = NoiseModel.from_units(**STUDY_NOISE)
    sens = sensitivity(st.base_T_gripper, st.cam_T_target, noise=noise, trials=TRIALS, seed=shifted(3), progress=False)
    sd = sens.to_dict()
    sd["sweeps"] = [sweep("angle", [20.0, 60.0, 120.0], noise=noise, trials=200, seed=shifted(1), progress=False).to_dict()]
    p = cal.Z[:3, 3]
    bounds = [[p[0] - 1.0, p[0] + 1.0], [p[1] - 1.0, p[1] + 1.0], [p[2] - 1.0, p[2] + 1.0]]
    cand = generate_candidates(120, X=cal.X, Z=cal.Z, bounds=bounds, seed=shifted(2))
    plan = choose_poses(cand, K_PLAN, X=cal.X, Z=cal.Z, noise=noise, bounds=bounds, exchange_passes=0)
    return sd, plan.to_dict()


@pytest.fixture(scope="module")
def data():
    rng = seeded(1)
    st = simulate.add_noise(rng, simulate.stations(rng, 10), robot_rot=1e-4, sensor_rot=1e-3, sensor_trans=1e-3)
    cal = calibrate(st.base_T_gripper, st.cam_T_target)
    sens, plan = _studies(st, cal)
    return result_dict(cal, inputs={"robot": "robot.csv", "sensor": "sensor.csv"}, extra={
        "rejected": [{"station": 4, "reason": "translation residual above 3 sigma"}],
        "uncertainty": {"X_rotation_std_deg": 0.02, "X_translation_std_mm": 0.4},
        "sensitivity": sens, "plan": plan,
        "timesync": {"offset_s": 0.037, "offset_std_s": 0.0004}})


def test_self_contained(data):
    html = render_report(data)
    # no external resources: the only URL is the SVG namespace
    assert set(re.findall(r"https?://[^\s\"'<>]+", html)) <= {"http://www.w3.org/2000/svg"}
    assert not re.search(r"<(script|link|img)[^>]+(src|href)=", html)
    for sid in ("residual-rot", "residual-trans", "frames-3d", "result-table", "rejected"):
        assert f'id="{sid}"' in html or f"id='{sid}'" in html, sid
    assert html.count('class="bar rejected"') == 2          # station 4 in both plots
    for word in ("translation residual above 3 sigma", "X_rotation_std_deg", "Sensitivity", "Motion plan",
                 "Time alignment", "gripper_T_cam", "quaternion [x y z w]"):
        assert word in html, word


def _svg(html, sid):
    m = re.search(rf'<svg id="{sid}".*?</svg>', html, re.S)
    assert m, sid
    return m.group(0)


def test_sensitivity_section_is_tables_and_plots(data):
    html = render_report(data)
    sens = data["sensitivity"]
    # error distributions as histograms: every trial counted, markers at the median and p95
    for sid, key in (("sensitivity-hist-rot", "rotation_deg"), ("sensitivity-hist-tra", "translation_mm")):
        svg = _svg(html, sid)
        counts = [int(c) for c in re.findall(r'class="bar hist"[^>]*>.*?: (\d+)</title>', svg)]
        assert len(counts) == 30 and sum(counts) == TRIALS
        assert f"median {sens[key]['median']:.3g}" in svg and f"p95 {sens[key]['p95']:.3g}" in svg
        assert "first-order median" in svg
    # per-station influence as bar charts, one bar per station, labelled from 1
    for sid, key in (("sensitivity-influence-rot", "influence_rot"), ("sensitivity-influence-tra", "influence_trans")):
        svg = _svg(html, sid)
        bars = re.findall(r'<rect class="bar (?:pos|neg)"[^>]*><title>station (\d+): ([-+0-9.e]+) %</title>', svg)
        assert sorted(int(b[0]) for b in bars) == list(range(1, 11))
        by = {r["station"]: 100 * r[key] for r in sens["influence"]}
        for st, val in bars:
            assert abs(float(val) - by[int(st)]) <= 1e-3 * max(1.0, abs(by[int(st)]))
        assert ('class="bar neg"' in svg) == any(v < 0 for v in by.values())
    for sid in ("sensitivity-data-influence-rot", "sensitivity-axes-rot", "sensitivity-axes-tra",
                "sensitivity-sweep-0-rot", "sensitivity-sweep-0-tra"):
        _svg(html, sid)
    for tid in ("sensitivity-errors", "sensitivity-noise", "sensitivity-per-axis", "sensitivity-sweep-0"):
        assert f"id='{tid}'" in html, tid
    # not a key/value dump of the study's data
    for raw in ("median_rot_deg_without", "influence_trans", "change_rot_deg", "handeye_sensitivity", "edges"):
        assert raw not in html, raw


def test_plan_section_tables_plots_and_poses_in_the_3d_view(data):
    html = render_report(data)
    plan = data["plan"]
    table = re.search(r"<table id='plan-poses'>.*?</table>", html, re.S).group(0)
    rows = re.findall(r"<tr><th>(\d+)</th><td>(\d+)</td>", table)
    assert [int(r[0]) for r in rows] == list(range(1, K_PLAN + 1))
    assert [int(r[1]) for r in rows] == [i + 1 for i in plan["chosen_candidates"]]
    # every chosen pose views the board from its front: view angle below 90 degrees
    angles = [float(a) for a in re.findall(r"<td><span class='num'>([0-9.]+)</span></td></tr>", table)]
    assert len(angles) == K_PLAN and max(angles) < 90
    assert "id='plan-verdict' class='ok'" in html and "id='plan-explanations'" in html
    for sid in ("plan-std-rot", "plan-std-tra"):
        assert "ML bound (Cramer-Rao)" in _svg(html, sid)
    # the chosen poses are drawn in the 3D view, with the target board
    scene = _svg(html, "frames-3d")
    for k in range(1, K_PLAN + 1):
        assert f">plan {k}</text>" in scene
    assert scene.count('class="path board"') == 1 and scene.count('class="path sight"') == K_PLAN
    info = json.loads(re.search(r"<script type='application/json' id='scene-data'>(.*?)</script>", html, re.S).group(1))
    assert info["planned"] == K_PLAN
    for raw in ("n_eligible_in_bounds", "handeye_plan", "chosen_candidates"):
        assert raw not in html, raw


def test_plan_alone_draws_a_scene_and_unknown_sections_fall_back_to_tables(data):
    d = {k: v for k, v in data.items() if k != "samples"}
    html = render_report(d)
    assert "holds no samples" not in html and ">plan 1</text>" in html       # the plan's poses are enough
    d["sensitivity"] = {"noise_deg": [0.05, 0.1], "x_error_mm": list(np.linspace(0.1, 2.0, 12))}
    d["plan"] = {"next_station": [0.1, 0.2, 0.3]}
    html = render_report(d)
    assert "x_error_mm" in html and "next_station" in html and "holds no samples" in html
    # a plan evaluation alone (handeye plan evaluate -o)
    d["plan"] = data["plan"]["evaluation"]
    html = render_report(d)
    assert "id='plan-verdict'" in html and 'id="plan-std-rot"' in html


def test_minimal_result_renders(data):
    d = {k: v for k, v in data.items() if k not in ("samples", "rejected", "uncertainty", "sensitivity", "plan", "timesync")}
    html = render_report(d)
    assert "holds no samples" in html and "no uncertainty estimate" in html and "No station was rejected" in html


def _chromium():
    for name in (os.environ.get("HANDEYE_CHROMIUM"), "chromium", "chromium-browser", "google-chrome", "chrome"):
        if name and shutil.which(name):
            return shutil.which(name)
    return None


def test_renders_in_headless_chromium(tmp_path, data):
    exe = _chromium()
    if exe is None:
        if os.environ.get("HANDEYE_REQUIRE_BROWSER"):
            pytest.fail("HANDEYE_REQUIRE_BROWSER is set but no chromium was found")
        pytest.skip("chromium is not installed (apt-get install -y chromium)")
    page = tmp_path / "report.html"
    write_report(data, page)
    flags = [exe, "--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking", "--no-first-run",
             "--disable-component-update", "--disable-sync", f"--user-data-dir={tmp_path / 'profile'}"]
    dom = subprocess.run(flags + ["--dump-dom", page.as_uri()], capture_output=True, text=True, timeout=120).stdout
    body = re.search(r"<body[^>]*>", dom).group(0)
    assert 'data-rendered="1"' in body, "the inline script did not run to completion"
    n_seg = int(re.search(r'data-segments="(\d+)"', body).group(1))
    assert n_seg >= 3 * (2 + 2 * 10)                 # base, target, 10 cameras, 10 grippers, 3 axes each
    for sid in ("residual-rot", "residual-trans"):
        svg = re.search(rf'<svg id="{sid}".*?</svg>', dom, re.S).group(0)
        heights = [float(h) for h in re.findall(r'<rect class="bar[^"]*"[^>]*height="([0-9.]+)"', svg)]
        assert len(heights) == 10 and max(heights) > 10
    # after the script re-projected the scene, the axis lines are still finite numbers
    coords = re.findall(r'<line class="axis"[^>]*x1="([^"]+)"', dom)
    assert coords and all(np.isfinite(float(c)) for c in coords)
    # the planned poses were re-projected too (their path and lines of sight are polylines of finite points)
    for cls in ("board", "sight"):
        pts = re.findall(rf'<polyline class="path {cls}"[^>]*points="([^"]+)"', dom)
        assert pts and all(np.isfinite(float(v)) for p in pts for xy in p.split() for v in xy.split(","))
    # the study plots are in the rendered page: 30 histogram bins, one influence bar per station
    for sid in ("sensitivity-hist-rot", "sensitivity-hist-tra"):
        svg = re.search(rf'<svg id="{sid}".*?</svg>', dom, re.S).group(0)
        heights = [float(h) for h in re.findall(r'<rect class="bar hist"[^>]*height="([0-9.]+)"', svg)]
        assert len(heights) == 30 and max(heights) > 50
    svg = re.search(r'<svg id="sensitivity-influence-rot".*?</svg>', dom, re.S).group(0)
    assert len(re.findall(r'<rect class="bar (?:pos|neg)"', svg)) == 10
    assert len(re.findall(r"<tr><th>\d+</th>", re.search(r"<table id=\"?'?plan-poses.*?</table>", dom, re.S).group(0))) \
        == K_PLAN
    shot = tmp_path / "shot.png"
    subprocess.run(flags + ["--window-size=1000,9000", f"--screenshot={shot}", page.as_uri()], capture_output=True,
                   timeout=120)
    assert shot.exists() and shot.stat().st_size > 10_000
    cv2 = pytest.importorskip("cv2")
    img = cv2.imread(str(shot))
    # the bars of the residual plots are drawn in the bar colour #4c78a8 (BGR 168, 120, 76)
    bar = np.all(np.abs(img.astype(int) - [168, 120, 76]) < 12, axis=2)
    assert bar.sum() > 2000
    # the histograms' bins in #72a0c8 (BGR 200, 160, 114); the plan's second series and planned poses
    # in orange #f58518 (BGR 24, 133, 245)
    hist = np.all(np.abs(img.astype(int) - [200, 160, 114]) < 12, axis=2)
    orange = np.all(np.abs(img.astype(int) - [24, 133, 245]) < 16, axis=2)
    assert hist.sum() > 3000 and orange.sum() > 1500, (hist.sum(), orange.sum())


def test_uncertainty_and_rejections_render_as_tables():
    import warnings

    import handeye
    from handeye import se3, simulate
    from handeye.io import result_dict
    from handeye.report import render_report

    rng = seeded(5)
    st = simulate.add_noise(rng, simulate.stations(rng, 15), sensor_rot=1e-3, sensor_trans=1e-3)
    C = st.cam_T_target.copy()
    C[3] = se3.make(se3.rot([1.0, 0, 0], 0.4) @ C[3][:3, :3], C[3][:3, 3] + 0.03)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = handeye.calibrate(st.base_T_gripper, C, robust=True)
    html = render_report(result_dict(res))
    assert "id='uncertainty-X = gripper_T_cam'" in html and "std rotation [deg]" in html
    # station index 3 is shown as station 4: a person reads stations counted from 1
    assert "1 of 15 stations rejected" in html and "<td class='num'>4</td>" in html
    assert "station (from 1)" in html


def _axis_hits(img, intr, T, k, length, bgr, tol=40):
    """How many of 6 points along the projected target axis k have a pixel of colour bgr within 1 px."""
    P = (np.linspace(0.3, 0.85, 6)[:, None] * length * np.eye(3)[k]) @ T[:3, :3].T + T[:3, 3]
    hits = 0
    for u, v in np.round(intr.project(P)).astype(int):
        patch = img[v - 1:v + 2, u - 1:u + 2].reshape(-1, 3).astype(int)
        hits += bool((np.abs(patch - bgr).max(1) < tol).any())
    return hits


def test_image_overlays_draw_the_target_axes(tmp_path):
    cv2 = pytest.importorskip("cv2")
    import warnings

    from handeye.vision.pipeline import AXIS_BGR, calibrate_images, draw_target_axes
    from handeye.vision.render import default_camera, render_dataset
    from handeye.vision.targets import parse_target

    t, cam = parse_target("chessboard:9x6:0.025"), default_camera()
    ds = render_dataset(seeded(21), 6, t, cam)
    length = 0.5 * float(np.ptp(t.points[:, :2], axis=0).min())
    # the drawing itself, on a blank image: three axes in their colours, z into the board (away from the camera)
    blank = np.zeros((480, 640, 3), np.uint8)
    assert draw_target_axes(blank, cam, ds.cam_T_target[0], length)
    for k in range(3):
        assert _axis_hits(blank, cam, ds.cam_T_target[0], k, length, AXIS_BGR[k], tol=60) >= 5, k
    behind = ds.cam_T_target[0].copy()
    behind[2, 3] = -1.0
    assert not draw_target_axes(blank.copy(), cam, behind, length)
    # the overlays written by the pipeline carry the axes at the refined pose
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = calibrate_images(ds.base_T_gripper, ds.images, t, cam, overlays=tmp_path)
    files = sorted(tmp_path.glob("*_overlay.png"))
    assert len(files) == 6
    pred = res.reprojection.cam_T_target(res.base_T_gripper, res.setup)
    for f, T in zip(files, pred):
        img = cv2.imread(str(f))
        assert _axis_hits(img, cam, T, 2, length, AXIS_BGR[2]) >= 5, f.name


def test_essential_stations_are_flagged_and_the_index_base_is_honoured(data):
    import copy

    d = copy.deepcopy(data)
    infl = d["sensitivity"]["influence"]
    infl[0].update(essential=True, influence_rot=None, influence_trans=None)
    s1 = infl[0]["station"]                     # the study counts its stations from 1 (station_index_base: 1)
    assert d["sensitivity"]["station_index_base"] == 1
    html = render_report(d)
    svg = _svg(html, "sensitivity-influence-rot")
    assert svg.count('class="bar flagged"') == 1 and f"station {s1}: essential" in svg
    assert f"Essential: station {s1} " in html
    # an older file that counts its stations from 0 (no station_index_base) gives the same report
    for key in ("influence", "data_influence"):
        for r in d["sensitivity"][key]:
            r["station"] -= 1
    del d["sensitivity"]["station_index_base"]
    again = render_report(d)
    assert _svg(again, "sensitivity-influence-rot") == svg
    assert _svg(again, "sensitivity-data-influence-rot") == _svg(html, "sensitivity-data-influence-rot")


def test_report_states_the_refinement_as_the_summary_does():
    import warnings

    rng = seeded(8)
    st = simulate.add_noise(rng, simulate.stations(rng, 8), robot_rot=1e-4, sensor_rot=1e-3, sensor_trans=1e-3)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for refine, how in ((True, "zhuang_roth + maximum-likelihood refinement"), (False, "zhuang_roth (closed form)")):
            cal = calibrate(st.base_T_gripper, st.cam_T_target, refine=refine)
            html = render_report(result_dict(cal))
            assert how in cal.summary() and f"<h1>handeye calibration report: eye-in-hand, {how}</h1>" in html
            assert "id='other'" not in html
