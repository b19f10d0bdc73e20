"""The report's image and time-alignment sections: figures and formatted tables, not dumps.

Input is the plain data a result file holds: the ``images``, ``reprojection``, ``stations`` and
``target`` keys of a calibration from images (:meth:`handeye.vision.pipeline.VisionCalibration.to_dict`)
and the ``timesync`` section of one from time-stamped streams or a bag
(:meth:`handeye.timesync.SyncResult.to_dict`).  Stations are counted from 1 in everything drawn,
as in the rest of the report; covariances are shown as standard deviations in degrees and
millimetres and as correlations; every text from the file is escaped.  Overlay thumbnails are
drawn only when the caller passes them (:func:`handeye.vision.pipeline.overlay_thumbnails`, at
``calibrate --images --report``): a result file does not hold the detected points.
"""

from __future__ import annotations

import base64
import math
from html import escape
from pathlib import Path

import numpy as np

from . import svg

_PARAMS = ("rx", "ry", "rz", "tx", "ty", "tz")
#: Bounds on what one figure or table draws of a file (a foreign file must not make a huge page).
MAX_POINTS, MAX_ROWS = 2000, 500
#: Distortion coefficient names in OpenCV's order.
_DISTORTION = ("k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6")


def _num(v, fmt: str = ".4g") -> str:
    try:
        f = float(v)
    except (TypeError, ValueError):
        return escape(str(v))
    if not math.isfinite(f):
        return escape(str(f))
    return f"<span class='num'>{int(f) if fmt == 'd' else format(f, fmt)}</span>"


def _table(table_id: str, head, rows) -> str:
    h = "".join(f"<th>{c}</th>" for c in head)
    body = "".join("<tr>" + "".join(f"<td>{c}</td>" for c in r) + "</tr>" for r in rows)
    return f"<table id='{table_id}'><tr>{h}</tr>{body}</table>"


def _numbers(v, n=None) -> list | None:
    if not isinstance(v, list) or (n is not None and len(v) != n):
        return None
    if not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v):
        return None
    return [float(x) for x in v]


def is_images(data: dict) -> bool:
    """Whether ``data`` holds a calibration from images (the keys the image pipeline writes)."""
    return isinstance(data.get("images"), list) and isinstance(data.get("reprojection"), dict)


# ------------------------------------------------------------------------------------ images


def _intrinsics(intr: dict) -> str:
    K = np.asarray(intr["camera_matrix"], float)
    dist = _numbers(intr.get("distortion_coefficients")) or []
    size = intr.get("image_size")
    rows = [[f"{_num(K[0, 0], '.2f')}", f"{_num(K[1, 1], '.2f')}", f"{_num(K[0, 2], '.2f')}", f"{_num(K[1, 2], '.2f')}",
             ", ".join(f"{n} {_num(v, '.4g')}" for n, v in zip(_DISTORTION, dist)) or "none",
             escape(" x ".join(str(int(v)) for v in size)) if _numbers(size, 2) else "-"]]
    src = f"<p class='muted'>intrinsics: <code>{escape(str(intr.get('source', '')))}</code></p>" if intr.get("source") \
        else ""
    return _table("intrinsics", ["fx [px]", "fy [px]", "cx [px]", "cy [px]", "distortion (OpenCV)", "image [px]"],
                  rows) + src


def _fit(rep: dict) -> str:
    comps = rep.get("variance_components") or {}
    unit = {"pixel": ("px", 1.0), "robot_rot": ("deg", math.degrees(1.0)), "robot_trans": ("mm", 1e3)}
    rows = []
    for name, c in comps.items():
        if isinstance(c, dict) and name in unit:
            u, k = unit[name]
            rows.append([escape(name.replace("_", " ")), f"{_num(float(c['sigma']) * k)} {u}",
                         "estimated" if c.get("estimated") else "given", _num(c.get("redundancy"), ".3g")])
    noise = _table("variance-components", ["noise component", "sigma (1 per station / point)", "", "dof (redundancy)"], rows)
    converged = rep.get("converged")
    head = (f"<p>Reprojection fit: RMS {_num(rep.get('rms_px'), '.3f')} px ({_num(rep.get('rms_mm'), '.3f')} mm at "
            f"the target), pixel noise {_num(rep.get('sigma_px'), '.3f')} px; robot model "
            f"<code>{escape(str(rep.get('robot_model', '')))}</code>; {escape(str(rep.get('iterations', '?')))} "
            f"iterations, <span class='{'ok' if converged else 'warn'}'>"
            f"{'converged' if converged else 'NOT converged'}</span>.</p>")
    verdict = (rep.get("consistency") or {}).get("verdict")
    cons = f"<p id='robot-vs-images'>Robot poses against the images: {escape(str(verdict))}</p>" if verdict else ""
    return head + noise + cons


def _std_table(name: str, std: dict, cov) -> str:
    rot = _numbers(std.get("rotation_rad"), 3)
    trans = _numbers(std.get("translation_m"), 3)
    if rot is None or trans is None:
        return ""
    rows = [[f"<b>{escape(name)}</b>"] + [_num(math.degrees(v), ".4f") for v in rot] + [_num(1e3 * v, ".3f") for v in trans]]
    out = _table(f"std-{escape(name)}", ["", "std rx [deg]", "ry [deg]", "rz [deg]", "std tx [mm]", "ty [mm]", "tz [mm]"],
                 rows)
    C = np.asarray(cov, float) if cov is not None else None
    if C is not None and C.shape == (6, 6) and np.isfinite(C).all():
        d = np.sqrt(np.clip(np.diag(C), 0, None))
        with np.errstate(all="ignore"):
            R = C / np.outer(d, d)
        cells = [[f"<b>{p}</b>"] + [("-" if not np.isfinite(R[i, j]) else _num(R[i, j], "+.2f")) for j in range(6)]
                 for i, p in enumerate(_PARAMS)]
        out += (f"<details><summary>{escape(name)}: correlations of its 6 parameters (rotation [dtheta], "
                "translation [dt]; the covariance is the standard deviations above times these)</summary>"
                + _table(f"correlation-{escape(name)}", [""] + list(_PARAMS), cells) + "</details>")
    return out


def _station_labels(data: dict, n: int) -> list:
    st = _numbers(data.get("stations"))
    if st is not None and len(st) == n:
        return [str(int(v)) for v in st]
    return [str(k + 1) for k in range(n)]


def _per_station(data: dict, rep: dict) -> str:
    px = _numbers(rep.get("per_image_rms_px"))
    if not px:
        return ""
    labels = _station_labels(data, len(px))
    series = {"refined fit": px}
    for key, name in (("per_image_pnp_rms_px", "own PnP pose"), ("per_image_rms_px_robot_as_given", "robot poses as given")):
        v = _numbers(rep.get(key))
        if v is not None and len(v) == len(px):
            series[name] = v
    out = [svg.grouped_bars(labels, series, title="reprojection RMS of each station's image (stations from 1)",
                            unit="px", svg_id="images-rms-px",
                            width=min(940, max(480, 24 * len(px) * len(series) + 210)))]
    mm = _numbers(rep.get("per_image_rms_mm"))
    if mm is not None and len(mm) == len(px):
        out.append(svg.bar_chart(mm, labels=labels, title="reprojection RMS at the target", unit="mm",
                                 svg_id="images-rms-mm"))
    corr = rep.get("robot_corrections")
    if isinstance(corr, dict):
        for key, unit, what in (("rotation_deg", "deg", "rotation"), ("translation_mm", "mm", "translation")):
            v = _numbers(corr.get(key))
            if v is not None and len(v) == len(px):
                out.append(svg.bar_chart(v, labels=labels, title=f"estimated robot pose correction: {what}", unit=unit,
                                         svg_id=f"robot-correction-{what}"))
        if corr.get("definition"):
            out.append(f"<p class='muted'>{escape(str(corr['definition']))}</p>")
    return "<div class='plots'>" + "".join(out) + "</div>"


def _images_table(images: list) -> str:
    rows = []
    for k, im in enumerate(images[:MAX_ROWS]):
        if not isinstance(im, dict):
            continue
        st = im.get("station", k + 1)
        used = bool(im.get("accepted"))
        note = "; ".join(str(x) for x in ([im["reason"]] if im.get("reason") else []) + list(im.get("flags") or []))
        rows.append([_num(st, "d") if isinstance(st, int) else escape(str(st)),
                     f"<code>{escape(Path(str(im.get('image', ''))).name)}</code>",
                     "<span class='ok'>used</span>" if used else "<span class='bad'>rejected</span>",
                     _num(im.get("n_points"), "d") if isinstance(im.get("n_points"), int) else "-",
                     _num(100 * float(im["coverage"]), ".1f") + " %" if _numbers([im.get("coverage")]) else "-",
                     _num(im.get("sharpness"), ".0f") if _numbers([im.get("sharpness")]) else "-",
                     _num(im.get("pnp_rms_px"), ".3f") if _numbers([im.get("pnp_rms_px")]) else "-",
                     escape(note)])
    more = (f"<p class='muted'>&hellip; {len(images) - MAX_ROWS} more images not listed</p>"
            if len(images) > MAX_ROWS else "")
    return _table("images-table", ["station", "image", "", "points", "coverage", "sharpness", "PnP RMS [px]",
                                   "reason, notes"], rows) + more


def _station_tests(rep: dict) -> str:
    bad = [t for t in rep.get("station_tests") or [] if isinstance(t, dict) and not t.get("fits", True)]
    if not bad:
        return ""
    rows = [[_num(t.get("station"), "d") if isinstance(t.get("station"), int) else escape(str(t.get("station"))),
             _num(t.get("correction_deg"), ".4f"), _num(t.get("correction_mm"), ".3f"), _num(t.get("p_bonferroni"), ".3g")]
            for t in bad]
    return ("<p class='warn'>Stations whose image needs a robot pose correction beyond the others' robot error:</p>"
            + _table("station-tests", ["station", "correction [deg]", "correction [mm]", "p (Bonferroni)"], rows))


def _thumbnails(thumbs) -> str:
    if not thumbs:
        return ("<p class='muted' id='no-thumbnails'>Overlay thumbnails are drawn when the report is written with "
                "the calibration from images (<code>handeye calibrate</code> with its report option): a result file "
                "does not hold the detected points. The calibration's overlays option writes every overlay at full "
                "size.</p>")
    figs = []
    for t in thumbs:
        src = base64.b64encode(bytes(t["jpeg"])).decode("ascii")
        label = f"station {int(t['station'])}"
        figs.append(f"<figure class='thumb' data-station='{int(t['station'])}'><img alt='{escape(label)} overlay' "
                    f"src='data:image/jpeg;base64,{src}'><figcaption>{escape(label)} "
                    f"(<code>{escape(str(t.get('image', '')))}</code>): {escape(str(t.get('caption', '')))}"
                    "</figcaption></figure>")
    return ("<p class='muted'>Overlays: detected points green circles (the first one ringed in blue), points "
            "reprojected through the refined X, Z and robot pose red crosses, the target's axes; the rejected images "
            "and those that fit worst.</p><div class='plots' id='thumbnails'>" + "".join(figs) + "</div>")


def images_section(data: dict, thumbnails=()) -> str:
    """The section of a calibration from images."""
    rep, images = data["reprojection"], data["images"]
    used = sum(1 for im in images if isinstance(im, dict) and im.get("accepted"))
    out = [f"<p>{used} of {len(images)} images used; target <code>{escape(str(data.get('target', '')))}</code>. "
           "Stations are counted from 1: station k is robot pose row k and the k-th image in the order used.</p>"]
    if isinstance(rep.get("intrinsics"), dict) and "camera_matrix" in rep["intrinsics"]:
        out.append("<h3>Intrinsics</h3>" + _intrinsics(rep["intrinsics"]))
    out.append("<h3>Reprojection fit</h3>" + _fit(rep))
    out.append(_per_station(data, rep))
    out.append(_station_tests(rep))
    stds = [_std_table(k, rep[f"{k}_std"], rep.get(f"{k}_covariance")) for k in ("X", "Z")
            if isinstance(rep.get(f"{k}_std"), dict)]
    if any(stds):
        out.append("<h3>Uncertainty of the pixel fit</h3><p class='muted'>1-sigma, "
                   f"{escape(str(rep.get('perturbation', '')))}.</p>" + "".join(stds))
    out.append("<h3>Images</h3>" + _images_table(images) + _thumbnails(thumbnails))
    out += [f"<p class='muted'>note: {escape(str(n))}</p>" for n in data.get("notes") or []]
    return "".join(out)


# ----------------------------------------------------------------------------- time alignment


def is_timesync(sec) -> bool:
    return isinstance(sec, dict) and "offset_s" in sec


def timesync_section(sec: dict) -> str:
    """The time alignment: the offset with its error, the clock-offset plot (the cross-correlation
    of the angular speeds against the offset searched), the stations' capture times and their intervals."""
    off, std = float(sec["offset_s"]), sec.get("offset_std_s")
    rows = [["clock offset", f"{_num(1e3 * off, '.3f')} ms" + (f" &plusmn; {_num(1e3 * float(std), '.3f')} ms (1 sigma)"
                                                            if _numbers([std]) else ""),
             escape(str(sec.get("definition", "t_robot = t_sensor + offset")))],
            ["how", escape(str(sec.get("method", ""))) + (" (refined jointly with X)" if sec.get("refined_with_X") else ""),
             f"correlation {_num(sec.get('correlation'), '.3f')} over {_num(sec.get('overlap_s'), '.1f')} s, grid step "
             f"{_num(1e3 * float(sec.get('grid_step_s') or 0), '.3g')} ms"],
            ["stations", f"{escape(str(sec.get('n_stations', '?')))} {escape(str(sec.get('station_selection', '')))}", ""]]
    out = [_table("timesync-table", ["", "value", ""], rows)]
    curve = sec.get("correlation_curve")
    x = _numbers(curve.get("offset_s")) if isinstance(curve, dict) else None
    y = _numbers(curve.get("correlation")) if isinstance(curve, dict) else None
    if x and y and len(x) == len(y) and len(x) > 1:
        keep = np.linspace(0, len(x) - 1, min(len(x), MAX_POINTS)).round().astype(int)
        x, y = [x[k] for k in keep], [y[k] for k in keep]
        out.append(svg.curve_chart([1e3 * v for v in x], y, title="clock offset: correlation of the two streams' "
                                   "angular speeds against the offset tried", svg_id="clock-offset",
                                   xlabel="offset t_robot - t_sensor [ms]", ylabel="correlation",
                                   marker=(f"{1e3 * off:.2f} ms", 1e3 * off,
                                           1e3 * float(std) if _numbers([std]) else 0.0)))
    else:
        out.append("<p class='muted' id='no-clock-offset-plot'>No correlation curve in this result (a given offset, "
                   "or a file written before handeye kept it): no clock-offset plot.</p>")
    t = _numbers(sec.get("station_stamps_s"))
    if t:
        t0 = t[0]
        keep = np.linspace(0, len(t) - 1, min(len(t), MAX_POINTS)).round().astype(int)
        shown = "" if len(keep) == len(t) else f", {len(keep)} of {len(t)} drawn"
        out.append(svg.timeline([t[k] - t0 for k in keep], labels=[str(k + 1) for k in keep], svg_id="capture-times",
                                title=f"capture times of the stations (from 1; sensor clock, 0 = {t0:.3f} s{shown})"))
        if len(t) > 2:
            d = np.diff(np.asarray(t))
            counts, edges = np.histogram(d, bins=min(20, max(3, len(d) // 2)))
            out.append(svg.histogram(edges, counts, title="intervals between consecutive stations", unit="s",
                                     svg_id="capture-intervals", ylabel="intervals",
                                     markers=[("median", float(np.median(d)), "#222222")]))
    out += [f"<p class='muted'>note: {escape(str(n))}</p>" for n in sec.get("notes") or []]
    return "".join(out)
