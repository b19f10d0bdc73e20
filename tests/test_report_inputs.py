"""The report's image and time-alignment sections are figures and tables (issue 24, section 3,
item 5): per-station bars numbered from 1, standard deviations with units instead of raw
covariances, overlay thumbnails, a timeline and a histogram of the capture times, a clock-offset
plot; nothing from the file unescaped, no raw arrays."""

from __future__ import annotations

import base64
import copy
import re

import numpy as np
import pytest

from conftest import seeded
from handeye import se3, simulate
from handeye.cli import main
from handeye.io import read_result, write_tum
from handeye.io.trajectories import Trajectory
from handeye.report import render_report
from handeye.report import svg as svgmod

HOSTILE = "<script>alert(1)</script>&\"'"


def _section(html: str, sec_id: str) -> str:
    i = html.index(f"<h2 id='{sec_id}'>")
    j = html.find("<h2 ", i + 5)
    return html[i: j if j > 0 else len(html)]


def _no_raw_arrays(text: str) -> None:
    """No Python/JSON list of numbers, no long scientific-notation dumps, in the section's text."""
    plain = re.sub(r"<[^>]+>", " ", re.sub(r"<svg.*?</svg>", " ", text, flags=re.S))
    assert not re.search(r"\[\s*-?\d[\d.e+-]*\s*,\s*-?\d[\d.e+-]*\s*,", plain), plain[:2000]
    assert not re.search(r"(-?\d\.\d+e[+-]\d+\s+){4,}", plain)


def _bar_labels(svg_text: str) -> list:
    """The tick labels under the bars of one bar chart / grouped bar chart."""
    return [int(m) for m in re.findall(r'class="tick" text-anchor="middle">(\d+)</text>', svg_text)]


def _svg(html: str, svg_id: str) -> str:
    m = re.search(rf'<svg id="{svg_id}".*?</svg>', html, re.S)
    assert m, svg_id
    return m.group(0)


# --------------------------------------------------------------------------------- images


@pytest.fixture(scope="module")
def image_run(tmp_path_factory):
    pytest.importorskip("cv2")
    from handeye.vision.render import default_camera, render_dataset, write_dataset
    from handeye.vision.targets import parse_target

    d = tmp_path_factory.mktemp("images")
    spec = "charuco:7x5:0.035:0.026"
    X = se3.make(se3.rot([0.2, -0.3, 1.0], np.radians(35.0)), [0.03, -0.05, 0.11])
    ds = render_dataset(seeded(2026), 8, parse_target(spec), default_camera(), X=X, noise=4.0, blur_px=0.8)
    paths = write_dataset(ds, d)
    code = main(["calibrate", "--images", paths["images"], "--target", spec, "--intrinsics", paths["intrinsics"],
                 "--robot", paths["robot"], "--setup", "eye-in-hand", "-o", str(d / "r.yaml"),
                 "--report", str(d / "r.html"), "-q"])
    assert code == 0
    return d


def test_image_section_has_its_figures(image_run):
    html = (image_run / "r.html").read_text()
    sec = _section(html, "images")
    data = read_result(image_run / "r.yaml")
    n = len(data["reprojection"]["per_image_rms_px"])
    for svg_id in ("images-rms-px", "images-rms-mm", "robot-correction-rotation", "robot-correction-translation"):
        labels = _bar_labels(_svg(sec, svg_id))
        assert labels == list(range(1, n + 1)), (svg_id, labels)        # stations from 1, one per image used
    for table in ("intrinsics", "variance-components", "std-X", "std-Z", "correlation-X", "images-table"):
        assert f"id='{table}'" in sec
    # standard deviations in deg and mm, matching the file's covariance
    std = np.degrees(data["reprojection"]["X_std"]["rotation_rad"][0])
    assert f"{std:.4f}" in re.search(r"<table id='std-X'>.*?</table>", sec, re.S).group(0)
    assert "std rx [deg]" in sec and "std tx [mm]" in sec
    _no_raw_arrays(sec)
    # the images table numbers its rows from 1
    rows = re.findall(r"<tr><td><span class='num'>(\d+)</span></td><td><code>", sec)
    assert [int(r) for r in rows] == list(range(1, len(data["images"]) + 1))
    # nothing of the image section is left to 'Other sections'
    assert "id='other'" not in html


def test_image_report_embeds_small_overlay_thumbnails(image_run):
    sec = _section((image_run / "r.html").read_text(), "images")
    thumbs = re.findall(r"<figure class='thumb' data-station='(\d+)'><img alt='station \d+ overlay' "
                        r"src='data:image/jpeg;base64,([A-Za-z0-9+/=]+)'>", sec)
    assert 1 <= len(thumbs) <= 4
    assert all(int(s) >= 1 for s, _ in thumbs)
    import cv2

    for _, b64 in thumbs:
        raw = base64.b64decode(b64)
        assert len(raw) < 40_000                                  # small
        img = cv2.imdecode(np.frombuffer(raw, np.uint8), cv2.IMREAD_COLOR)
        assert img.shape[1] == 240 and img.shape[0] < 240
        img = img.astype(int)
        # the rendered image is grey: the green circles of the detected points and the coloured axes are the overlay
        assert (img[..., 1] - np.maximum(img[..., 0], img[..., 2]) > 40).sum() >= 50
        assert (img.max(-1) - img.min(-1) > 60).sum() >= 50


def test_report_of_an_image_result_file_says_where_thumbnails_come_from(image_run, tmp_path):
    html = render_report(read_result(image_run / "r.yaml"))
    sec = _section(html, "images")
    assert "id='no-thumbnails'" in sec and "data:image" not in sec
    assert 'id="images-rms-px"' in sec


def test_image_section_escapes_what_the_file_says(image_run):
    data = read_result(image_run / "r.yaml")
    data["target"] = HOSTILE
    data["notes"] = [HOSTILE]
    data["images"][0]["image"] = f"/x/{HOSTILE}.png"
    data["images"][0]["flags"] = [HOSTILE]
    data["reprojection"]["consistency"]["verdict"] = HOSTILE
    data["reprojection"]["robot_model"] = HOSTILE
    data["reprojection"]["intrinsics"]["source"] = HOSTILE
    thumbs = [{"station": 1, "image": HOSTILE, "caption": HOSTILE, "jpeg": b"\xff\xd8\xff"}]
    html = render_report(data, thumbnails=thumbs)
    assert "<script>alert" not in html and "&lt;script&gt;alert(1)&lt;/script&gt;" in html
    sec = _section(html, "images")
    assert "does not have the layout" not in sec and "id='thumbnails'" in sec     # drawn, not the fallback
    assert sec.count("&lt;script&gt;alert(1)&lt;/script&gt;") >= 8


def test_a_foreign_image_section_falls_back_to_tables(image_run):
    data = read_result(image_run / "r.yaml")
    data["reprojection"]["intrinsics"]["camera_matrix"] = "not a matrix"
    html = render_report(data)
    assert "<h2 id='images'>" in html and "does not have the layout" in _section(html, "images")


# ------------------------------------------------------------------------- time alignment


def _write_csv(path, T, stamps):
    q = se3.quat_from_matrix(T[:, :3, :3])
    rows = [",".join(repr(float(v)) for v in (s, *T[k, :3, 3], *q[k])) for k, s in enumerate(stamps)]
    path.write_text("stamp,x,y,z,qx,qy,qz,qw\n" + "\n".join(rows) + "\n")


@pytest.fixture(scope="module")
def sync_run(tmp_path_factory):
    d = tmp_path_factory.mktemp("sync")
    s = simulate.streams(seeded(21), 7, offset=0.037, dwell=0.8, move=1.0)
    write_tum(d / "robot.tum", Trajectory(s.robot_stamps, s.base_T_gripper, "x", "base_T_gripper"))
    _write_csv(d / "camera.csv", s.cam_T_target, s.sensor_stamps)
    assert main(["calibrate", "--robot", str(d / "robot.tum"), "--sensor", str(d / "camera.csv"), "--sync",
                 "--setup", "eye-in-hand", "-o", str(d / "r.yaml"), "--report", str(d / "r.html"), "-q"]) == 0
    return d


def test_time_alignment_section_has_its_figures(sync_run):
    data = read_result(sync_run / "r.yaml")
    ts = data["timesync"]
    sec = _section((sync_run / "r.html").read_text(), "timesync")
    assert "id='timesync-table'" in sec and f"{1e3 * ts['offset_s']:.3f}" in sec
    # the clock-offset plot: the correlation curve, its peak marked at the offset found
    plot = _svg(sec, "clock-offset")
    assert 'class="marker"' in plot and f"{1e3 * ts['offset_s']:.2f} ms" in plot
    curve = ts["correlation_curve"]
    assert 10 < len(curve["offset_s"]) <= 400 and len(curve["offset_s"]) == len(curve["correlation"])
    k = int(np.argmax(curve["correlation"]))
    assert abs(curve["offset_s"][k] - ts["offset_s"]) < 3 * ts["grid_step_s"] + 1e-9
    assert max(abs(v) for v in curve["offset_s"]) <= 1.0 + 1e-9          # the --max-offset searched
    # capture times: a timeline with one mark per station, labelled from 1, and the intervals' histogram
    line = _svg(sec, "capture-times")
    assert len(re.findall(r'class="event"', line)) == ts["n_stations"]
    assert re.findall(r"<title>station (\d+):", line) == [str(i + 1) for i in range(ts["n_stations"])]
    hist = _svg(sec, "capture-intervals")
    counts = [int(c) for c in re.findall(r": (\d+)</title></rect>", hist)]
    assert sum(counts) == ts["n_stations"] - 1
    assert 'class="series"' not in line                                 # not a line chart of the stamps
    _no_raw_arrays(sec)


def test_time_alignment_of_a_given_offset_or_an_old_file(sync_run):
    data = read_result(sync_run / "r.yaml")
    old = copy.deepcopy(data)
    del old["timesync"]["correlation_curve"]
    old["timesync"]["method"] = HOSTILE
    old["timesync"]["notes"] = [HOSTILE]
    sec = _section(render_report(old), "timesync")
    assert "id='no-clock-offset-plot'" in sec and 'id="capture-times"' in sec
    assert "<script>alert" not in sec and "&lt;script&gt;" in sec
    bad = copy.deepcopy(data)
    bad["timesync"]["offset_s"] = "soon"
    sec = _section(render_report(bad), "timesync")
    assert "does not have the layout" in sec


def test_generic_charts_count_from_1():
    html = render_report({**read_result_minimal(), "extra_series": [float(v) for v in range(12)]})
    other = _section(html, "other")
    assert "item (from 1)" in other and '<text x="56" y="156" class="tick">1</text>' in other


def read_result_minimal() -> dict:
    rng = seeded(5)
    st = simulate.stations(rng, 6)
    from handeye.calibration import calibrate
    from handeye.io import result_dict

    return result_dict(calibrate(st.base_T_gripper, st.cam_T_target, refine=False))


def test_curve_chart_and_timeline_escape_and_scale():
    out = svgmod.curve_chart([-1, 0, 1], [-0.2, 0.9, 0.1], title=HOSTILE, svg_id="c", xlabel=HOSTILE, ylabel="y",
                             marker=(HOSTILE, 0.0, 0.1))
    assert "<script>" not in out and out.count("&lt;script&gt;") >= 3
    pts = [tuple(map(float, p.split(","))) for p in re.search(r'points="([^"]+)"', out).group(1).split()]
    assert pts[1][1] < pts[0][1] and pts[1][1] < pts[2][1]               # the peak is drawn highest
    tl = svgmod.timeline([0.0, 1.0, 5.0], title=HOSTILE, svg_id="t")
    xs = [float(v) for v in re.findall(r'class="event" data-item="\d" x1="([\d.]+)"', tl)]
    assert xs[0] < xs[1] < xs[2] and (xs[2] - xs[1]) > 3 * (xs[1] - xs[0])   # drawn to scale
