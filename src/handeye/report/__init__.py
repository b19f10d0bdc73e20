"""A self-contained HTML report of a calibration result: one file, no network, no CDN.

Everything is inline: CSS, SVG plots drawn in Python (:mod:`handeye.report.svg`), and a short
script that lets the 3D view be turned (the static SVG is complete without it).  Sections:
the result (X and Z, frames, units, uncertainty when the result holds one), per-station
residual plots, a 3D view of the base, gripper, camera and target frames, rejected stations
and why, motion diagnostics and warnings, and any ``timesync``, ``doctor``, ``sensitivity`` or
``plan`` sections of the result.  Sensitivity studies and plans are drawn as tables and plots
(:mod:`handeye.report.studies`), and a plan's chosen poses join the 3D view.  Stations are
counted from 1 in everything drawn.

Input is the result dict (:func:`handeye.io.read_result`, or ``Calibration.to_dict()``).
"""

from __future__ import annotations

import json
from html import escape

import numpy as np

from .. import se3
from . import inputs, studies, svg

__all__ = ["render_report", "write_report"]

KNOWN = {"handeye_result", "conventions", "setup", "method", "pairing", "n_stations", "n_motions", "X", "Z",
         "residuals", "diagnostics", "warnings", "samples", "inputs", "frame_names", "uncertainty",
         "covariance", "rejected", "outliers", "timesync", "doctor", "sensitivity", "plan", "refined",
         "cross_validation", "given", "target", "station_numbering", "stations", "reprojection", "images", "notes"}

CSS = """
body{font-family:system-ui,-apple-system,Segoe UI,Roboto,sans-serif;margin:24px auto;max-width:980px;color:#222;padding:0 12px}
h1{font-size:1.5em;margin-bottom:0}h2{font-size:1.15em;border-bottom:1px solid #ddd;padding-bottom:3px;margin-top:28px}
table{border-collapse:collapse;margin:6px 0;display:block;overflow-x:auto;max-width:100%}td,th{border:1px solid #ddd;padding:3px 7px;text-align:left;vertical-align:top;font-size:.9em}
th{background:#f5f5f5}code,.num{font-family:ui-monospace,Menlo,Consolas,monospace}
.warn{color:#8a4b00}.ok{color:#1a7f37}.bad{color:#b42318}.muted{color:#666;font-size:.9em}
svg .title{font-size:13px;font-weight:600}svg .tick{font-size:10px;fill:#444}svg .grid{stroke:#e6e6e6}
svg .bar{fill:#4c78a8}svg .bar.rejected{fill:#bbb;stroke:#b42318;stroke-dasharray:2 2}svg .rms{stroke:#e45756;stroke-dasharray:4 3}
svg .series{fill:none;stroke:#4c78a8;stroke-width:2}svg .path{fill:none;stroke-width:1;stroke-dasharray:3 3;opacity:.7}
svg.scene{background:#fbfbfb;border:1px solid #eee}svg .label{font-size:10px;fill:#333}
svg .bar.pos{fill:#4c78a8}svg .bar.neg{fill:#f58518}svg .bar.hist{fill:#72a0c8}
.plots{display:flex;flex-wrap:wrap;gap:8px}h3{font-size:1em;margin:18px 0 4px}
svg .path.board{stroke-dasharray:none;stroke-width:2;fill:#d9d9d9;fill-opacity:.5;opacity:1}
svg .path.sight{stroke-dasharray:2 4;opacity:.45}
figure.thumb{margin:0;max-width:240px}figure.thumb img{width:240px;height:auto;border:1px solid #ddd}
figure.thumb figcaption{font-size:.8em;color:#444;overflow-wrap:anywhere}
"""

JS = """
(function(){
  var el=document.getElementById('scene-data'); if(!el){document.body.dataset.rendered='1';return;}
  var d=JSON.parse(el.textContent), svgEl=document.getElementById('frames-3d');
  var az=document.getElementById('azimuth'), elv=document.getElementById('elevation');
  function proj(p,a,e){var ca=Math.cos(a),sa=Math.sin(a),ce=Math.cos(e),se=Math.sin(e);
    var x=p[0]-d.centre[0],y=p[1]-d.centre[1],z=p[2]-d.centre[2];var u=ca*x-sa*y,dep=sa*x+ca*y,v=ce*z-se*dep;
    return [d.width/2+d.scale*u,d.height/2-d.scale*v];}
  function draw(){var a=az.value*Math.PI/180,e=elv.value*Math.PI/180;
    var lines=svgEl.querySelectorAll('line.axis'),labels=svgEl.querySelectorAll('text.label'),paths=svgEl.querySelectorAll('polyline.path');
    for(var i=0;i<lines.length;i++){var s=d.segments[+lines[i].dataset.seg],p=proj(s[0],a,e),q=proj(s[1],a,e);
      lines[i].setAttribute('x1',p[0].toFixed(1));lines[i].setAttribute('y1',p[1].toFixed(1));
      lines[i].setAttribute('x2',q[0].toFixed(1));lines[i].setAttribute('y2',q[1].toFixed(1));}
    for(var j=0;j<labels.length;j++){var s2=d.segments[+labels[j].dataset.seg],p2=proj(s2[0],a,e);
      labels[j].setAttribute('x',(p2[0]+4).toFixed(1));labels[j].setAttribute('y',(p2[1]-4).toFixed(1));}
    for(var k=0;k<paths.length;k++){paths[k].setAttribute('points',d.paths[k].map(function(p){var r=proj(p,a,e);return r[0].toFixed(1)+','+r[1].toFixed(1);}).join(' '));}
  }
  az.addEventListener('input',draw);elv.addEventListener('input',draw);draw();
  document.body.dataset.rendered='1';
  document.body.dataset.segments=String(svgEl.querySelectorAll('line.axis').length);
})();
"""


def _fmt(v) -> str:
    if isinstance(v, bool) or v is None:
        return escape(str(v))
    if isinstance(v, float):
        return f'<span class="num">{v:.6g}</span>'
    if isinstance(v, int):
        return f'<span class="num">{v}</span>'
    return escape(str(v))


#: Bounds on what the report renders of a section it does not know (``_generic``): a result file
#: from someone else must not be able to make a huge page.
GENERIC_MAX_DEPTH = 6
GENERIC_MAX_ITEMS = 100         # entries of one mapping or list shown
GENERIC_MAX_STRING = 2000       # characters of one string
GENERIC_MAX_CELLS = 20000       # values rendered in one section
GENERIC_MAX_POINTS = 2000       # points of one line chart (longer series are subsampled)


def _generic(obj, depth: int = 0, key: str = "x", budget: list | None = None) -> str:
    """Nested dicts/lists as tables; long numeric lists as line charts.

    Bounded: at most :data:`GENERIC_MAX_DEPTH` levels, :data:`GENERIC_MAX_ITEMS` entries per
    mapping or list, :data:`GENERIC_MAX_STRING` characters per string and
    :data:`GENERIC_MAX_CELLS` values per section; what is left out is said.
    """
    if budget is None:
        budget = [GENERIC_MAX_CELLS]
    if budget[0] <= 0:
        return "<span class='muted'>&hellip;</span>"
    budget[0] -= 1
    if depth > GENERIC_MAX_DEPTH and isinstance(obj, (dict, list)):
        return f"<span class='muted'>(nested deeper than {GENERIC_MAX_DEPTH} levels: not shown)</span>"

    def more(n_total, n_shown):
        return (f"<span class='muted'>&hellip; {n_total - n_shown} more not shown</span>"
                if n_total > n_shown else "")

    if isinstance(obj, dict):
        items = list(obj.items())[:GENERIC_MAX_ITEMS]
        rows = "".join(f"<tr><th>{_clip(k)}</th><td>{_generic(v, depth + 1, f'{key}-{str(k)[:40]}', budget)}</td></tr>"
                       for k, v in items)
        return f"<table>{rows}</table>" + more(len(obj), len(items))
    if isinstance(obj, list):
        if obj and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in obj):
            vals = np.array([float(v) if np.isfinite(float(v)) else np.nan for v in obj[:100_000]])
            if len(obj) > 8:
                budget[0] -= min(len(vals), GENERIC_MAX_POINTS)
                idx = np.arange(len(vals))
                if len(vals) > GENERIC_MAX_POINTS:
                    idx = np.linspace(0, len(vals) - 1, GENERIC_MAX_POINTS).round().astype(int)
                ok = np.isfinite(vals[idx])
                safe = "".join(c if c.isalnum() else "-" for c in key)[:80]
                if ok.sum() < 2:
                    return "<span class='muted'>(no finite values)</span>"
                note = (f"<span class='muted'>{len(obj)} values, {len(idx)} plotted</span>"
                        if len(idx) < len(obj) else "")
                return svg.line_chart(idx[ok] + 1, vals[idx][ok], title=key.split("-")[-1][:80], svg_id=f"plot-{safe}",
                                      xlabel="item (from 1)", width=520, height=160) + note
            return ", ".join(_fmt(float(v)) for v in obj)
        items = obj[:GENERIC_MAX_ITEMS]
        if items and all(isinstance(v, dict) for v in items):
            cols = list(dict.fromkeys(k for v in items for k in list(v)[:GENERIC_MAX_ITEMS]))[:GENERIC_MAX_ITEMS]
            head = "".join(f"<th>{_clip(c)}</th>" for c in cols)
            body = "".join("<tr>" + "".join(f"<td>{_generic(v.get(c, ''), depth + 1, budget=budget)}</td>" for c in cols)
                           + "</tr>" for v in items)
            return f"<table><tr>{head}</tr>{body}</table>" + more(len(obj), len(items))
        return "<br>".join(_generic(v, depth + 1, budget=budget) for v in items) + more(len(obj), len(items))
    if isinstance(obj, str):
        return _clip(obj)
    return _fmt(obj)


def _clip(s) -> str:
    """A string escaped and cut at :data:`GENERIC_MAX_STRING` characters."""
    s = str(s)
    if len(s) > GENERIC_MAX_STRING:
        return escape(s[:GENERIC_MAX_STRING]) + f"<span class='muted'>&hellip; ({len(s)} characters)</span>"
    return escape(s)


def _pose_table(data: dict) -> str:
    names = data.get("frame_names") or {}
    rows = []
    for key in ("X", "Z"):
        p = data[key]
        par, ch = p["parent_frame"], p["child_frame"]
        lab = f"{names.get(par, par)}_T_{names.get(ch, ch)}" if names else p["name"]
        rows.append(
            f"<tr><th>{key}</th><td><code>{escape(p['name'])}</code><br><span class='muted'>{escape(lab)}</span></td>"
            f"<td class='num'>{' '.join(f'{v:.6f}' for v in p['translation_m'])}</td>"
            f"<td class='num'>{' '.join(f'{v:.6f}' for v in p['quaternion_xyzw'])}</td>"
            f"<td class='num'>{' '.join(f'{v:.4f}' for v in p['axis'])} / {p['angle_deg']:.4f}&deg;</td></tr>")
    return ("<table id='result-table'><tr><th></th><th>transform (maps child into parent)</th><th>translation [m]</th>"
            "<th>quaternion [x y z w]</th><th>axis / angle</th></tr>" + "".join(rows) + "</table>")


def _uncertainty_block(name: str, u: dict) -> str:
    """One transform's uncertainty (the ``uncertainty`` section written by :mod:`handeye.result`)."""
    rows = []
    for i, ax in enumerate("xyz"):
        ri, ti = u["interval_rotation_deg"][i], u["interval_translation_m"][i]
        rows.append(f"<tr><th>{ax}</th><td class='num'>{u['std_rotation_deg'][i]:.4f}</td>"
                    f"<td class='num'>[{ri[0]:+.4f}, {ri[1]:+.4f}]</td>"
                    f"<td class='num'>{u['std_translation_mm'][i]:.3f}</td>"
                    f"<td class='num'>[{ti[0]:.6f}, {ti[1]:.6f}]</td></tr>")
    lvl = round(100 * float(u.get("level", 0.95)))
    cov = "<br>".join(" ".join(f"{v: .3e}" for v in row) for row in u.get("covariance", []))
    return (f"<h3>{escape(name)}</h3><table class='uncertainty' id='uncertainty-{escape(name)}'>"
            f"<tr><th>axis</th><th>std rotation [deg]</th><th>{lvl}% interval, rotation error [deg]</th>"
            f"<th>std translation [mm]</th><th>{lvl}% interval, translation [m]</th></tr>{''.join(rows)}</table>"
            f"<p>{lvl}% bounds: rotation error &le; {u['bound_rotation_deg']:.4f}&deg;, translation error &le; "
            f"{u['bound_translation_mm']:.3f} mm. <span class='muted'>{escape(str(u.get('covariance_convention', '')))}"
            "</span></p>"
            f"<details><summary>6x6 covariance ({escape(str(u.get('covariance_order', '')))})</summary>"
            f"<pre>{cov}</pre></details>")


def _noise_levels(model: dict, data: dict) -> str:
    """Where the error comes from: the estimated robot and camera noise levels (summary lines of
    :func:`handeye.result.noise_lines`); nothing for a given noise model or a malformed file."""
    from ..result import noise_lines

    try:
        lines = noise_lines(model, "sigmas" in model, int(data.get("n_stations", 0)))
    except (KeyError, TypeError, ValueError, AttributeError, IndexError):
        return ""
    if not lines:
        return ""
    return ("<ul id='noise-levels'>" + "".join(f"<li>{escape(line.strip())}</li>" for line in lines) + "</ul>")


def _given(data: dict) -> str:
    """What a 4-axis calibration took from the user (``given``, :mod:`handeye.reduced`)."""
    g = data.get("given")
    if not isinstance(g, dict):
        return ""
    try:
        value = f"{float(g['camera_z_m']):.6f} m"
        axis = " ".join(f"{float(v):.4f}" for v in g["axis_X"])
    except (KeyError, TypeError, ValueError):
        return _generic(g, key="given")
    yaw = ""
    if "camera_yaw_deg" in g:
        try:
            yaw = (f" Also {escape(str(g.get('what_yaw', 'the yaw of X')))} = {float(g['camera_yaw_deg']):.6f} deg "
                   "(the rotation of X about the robot's axis, which these stations do not determine); an error of "
                   "e in it turns X about the axis by e.")
        except (TypeError, ValueError):
            yaw = f" Also the yaw of X: {escape(str(g.get('camera_yaw_deg')))} (not a number)."
    return (f"<p class='warn' id='given'><b>Given, not estimated</b> ({escape(str(g.get('dof')))}-axis robot): "
            f"{escape(str(g.get('what', '')))} = {escape(value)} (robot axis {escape(axis)} in the "
            f"{escape(str(g.get('frame', '')))} frame). The uncertainty above does not include the error of this "
            f"value: an error of d along the axis moves X and Z by d along it.{yaw}</p>")


def _uncertainty(data: dict) -> str:
    return _uncertainty_of(data) + _given(data)


def _uncertainty_of(data: dict) -> str:
    u = data.get("uncertainty")
    known = isinstance(u, dict) and all(
        isinstance(u.get(k), dict) and "std_rotation_deg" in u[k] for k in ("X", "Z") if k in u) and "X" in u
    if known:
        parts = [_uncertainty_block(f"{k} = {data[k]['name']}", u[k]) for k in ("X", "Z") if k in u]
        model = u.get("noise_model") or {}
        if model:
            parts.append(f"<p>Noise model: {escape(str(model.get('model', '')))}; level "
                         f"{escape(str(model.get('level', u.get('noise_level', ''))))}.</p>")
            parts.append(_noise_levels(model, data))
        return "".join(parts)
    parts = []
    for k in ("uncertainty", "covariance"):
        if k in data:
            parts.append(_generic(data[k], key=k))
    if not parts:
        return "<p class='muted' id='no-uncertainty'>The result holds no uncertainty estimate.</p>"
    return "".join(parts)


def _station_label(i) -> str:
    """A station index (from 0, as stored) as a person reads it: counted from 1."""
    return str(i + 1) if isinstance(i, int) and not isinstance(i, bool) else str(i)


def _rejected(data: dict) -> tuple[list, str]:
    rej = data.get("rejected", data.get("outliers"))
    items = rej if isinstance(rej, list) else (rej or {}).get("stations", [])
    if not items:
        return [], "<p class='muted'>No station was rejected.</p>"
    idx = [r.get("station", r.get("index")) if isinstance(r, dict) else r for r in items]
    idx = [i for i in idx if isinstance(i, int)]
    n = len((rej or {}).get("inliers", [])) if isinstance(rej, dict) else 0
    head = f"<p>{len(items)} of {n} stations rejected.</p>" if n else ""
    if all(isinstance(r, dict) for r in items):
        body = "".join(f"<tr><td class='num'>{escape(_station_label(r.get('station', r.get('index', ''))))}</td>"
                       f"<td>{escape(str(r.get('kind', '')))}</td><td>{escape(str(r.get('reason', '')))}</td></tr>"
                       for r in items)
        table = f"<table><tr><th>station (from 1)</th><th>kind</th><th>reason</th></tr>{body}</table>"
    else:
        table = _generic(items, key="rejected")
    return idx, f"<div id='rejected'>{head}{table}</div>"


#: Colour of the planned poses in the 3D view.
PLAN_COLOR = "#f58518"


def _cross_validation(cv: dict) -> str:
    """The ``cross_validation`` section (:func:`handeye.validation.cross_validate`): the verdict,
    and per station the leave-one-out prediction error next to its predicted 95 % bound."""
    if cv.get("skipped"):
        return f"<p class='muted'>Skipped: {escape(str(cv['skipped']))}</p>"
    t = cv["test"]
    cls = "ok" if cv.get("consistent") else "warn"
    out = [f"<p class='muted'>{escape(cv.get('definition', ''))}. Each station is predicted from the fit "
           "without it (deletion identities, no refit).</p>",
           f"<p class='{cls}'>Error bars {'believable' if cv.get('consistent') else 'NOT believable'}: "
           f"{escape(str(cv.get('verdict', '')))}; {escape(str(t.get('description', '')))}: statistic "
           f"{_fmt(t.get('statistic'))}.</p>"]
    labels = [str(s) for s in cv["stations"]]
    b = cv["predicted_bound_95"]
    for key, unit, what in (("rotation_deg", "deg", "rotation"), ("translation_mm", "mm", "translation")):
        out.append(svg.grouped_bars(labels, {"leave-one-out error": cv[key]["per_station"], "predicted 95% bound": b[key]},
                                    title=f"{what}: prediction error of each station vs its error bar", unit=unit,
                                    svg_id=f"loo-{what}", width=max(480, 40 * len(labels) + 200)))
    out += [f"<p class='muted'>{escape(str(n))}</p>" for n in cv.get("notes", [])]
    return "".join(out)


def _board(T: np.ndarray, L: float) -> np.ndarray:
    """Outline ``(5, 3)`` of a board in the target's z = 0 plane (not to scale: 2L x 1.5L)."""
    c = np.array([[0, 0, 0], [2 * L, 0, 0], [2 * L, 1.5 * L, 0], [0, 1.5 * L, 0], [0, 0, 0]], float)
    return c @ T[:3, :3].T + T[:3, 3]


def _scene(data: dict) -> tuple[str, dict] | tuple[None, None]:
    """The 3D view: base, recorded gripper and camera frames, the target (with a board outline),
    and the plan's chosen poses (orange path, labelled from 1) when the report has a plan."""
    smp = data.get("samples")
    plan = _planned_poses(data)
    if not smp and plan is None:
        return None, None
    names = data.get("frame_names") or {}

    def nm(role):
        return names.get(role, role)

    setup = data.get("setup", "eye_in_hand")
    try:
        X, Z = np.array(data["X"]["matrix"], float), np.array(data["Z"]["matrix"], float)
    except (KeyError, TypeError, ValueError):
        X = Z = None
    if plan is not None and (X is None or Z is None):
        X, Z, setup = plan["X"], plan["Z"], plan["setup"]
    if smp:
        G = se3.poses_from_quat_rows(smp["base_T_gripper"], "samples.base_T_gripper")
    else:
        G = np.zeros((0, 4, 4))
    Gp = plan["G"] if plan is not None else np.zeros((0, 4, 4))
    have_xz = X is not None and Z is not None
    if have_xz and setup == "eye_in_hand":
        cams, targets = G @ X, [Z]
        cams_p = Gp @ X
    elif have_xz:
        cams, targets = [X], G @ Z
        cams_p = [X]
    else:
        cams, targets, cams_p = np.zeros((0, 4, 4)), [], np.zeros((0, 4, 4))
    targets_p = Gp @ Z if have_xz and setup != "eye_in_hand" else np.zeros((0, 4, 4))
    pos = np.concatenate([G[:, :3, 3], Gp[:, :3, 3], np.asarray(cams).reshape(-1, 4, 4)[:, :3, 3],
                          np.asarray(targets).reshape(-1, 4, 4)[:, :3, 3], np.zeros((1, 3))])
    L = 0.12 * max(float(np.ptp(pos, axis=0).max()), 0.05)
    step = max(1, len(G) // 40)
    frames = [(nm("base"), np.eye(4), L)]
    frames += [(nm("target") if len(targets) == 1 else "", T, L if len(targets) == 1 else 0.5 * L) for T in targets[::step]]
    frames += [(nm("cam") if len(cams) == 1 else "", T, L if len(cams) == 1 else 0.5 * L) for T in cams[::step]]
    frames += [("", T, 0.35 * L) for T in G[::step]]
    if len(targets) > 1:
        frames[1] = (nm("target") + " (station 1)", targets[0], 0.5 * L)
    if len(cams) > 1:
        frames[1 + len(targets[::step])] = (nm("cam") + " (station 1)", cams[0], 0.5 * L)
    pstep = max(1, len(Gp) // 30)
    if setup == "eye_in_hand":
        frames += [(f"plan {k + 1}", T, 0.5 * L) for k, T in list(enumerate(cams_p))[::pstep]]
    else:
        frames += [(f"plan {k + 1}", T, 0.5 * L) for k, T in list(enumerate(targets_p))[::pstep]]
        if len(Gp) and not len(cams):
            frames += [(nm("cam"), X, L)]
    frames += [("", T, 0.3 * L) for T in Gp[::pstep]]
    segs = svg.frame_segments(frames)
    paths = []
    if len(G):
        paths.append((G[:, :3, 3], "#555"))
    if len(Gp):
        paths.append((Gp[:, :3, 3], PLAN_COLOR))
    boards = list(targets[:1]) if setup == "eye_in_hand" else list(targets[:1]) + list(targets_p[:1])
    paths += [(_board(T, L), "#777", "board") for T in boards]
    if setup == "eye_in_hand" and have_xz:
        # lines of sight of the planned cameras to the target origin
        paths += [(np.stack([T[:3, 3], Z[:3, 3]]), PLAN_COLOR, "sight") for T in cams_p[::pstep]]
    out = svg.scene_svg(segs, paths)
    P = np.concatenate([np.array([s[0], s[1]]) for s in segs] + [p[0] for p in paths])
    centre = 0.5 * (P.max(0) + P.min(0))
    radius = max(float(np.linalg.norm(P - centre, axis=1).max()), 1e-3)
    info = {"segments": [[s[0], s[1]] for s in segs], "paths": [p[0].tolist() for p in paths],
            "centre": centre.tolist(), "scale": 0.45 * 480 / radius, "width": 640, "height": 480,
            "planned": int(len(Gp))}
    return out, info


def _study(key: str, sec, data: dict | None = None, thumbnails=()) -> str:
    """A known section as tables and plots (:mod:`handeye.report.studies`, :mod:`handeye.report.inputs`),
    anything else as tables."""
    try:
        with np.errstate(all="ignore"):        # absurd numbers in a foreign file: no numpy chatter
            if key == "images" and data is not None and inputs.is_images(data):
                return inputs.images_section(data, thumbnails)
            if key == "timesync" and inputs.is_timesync(sec):
                return inputs.timesync_section(sec)
            if key == "sensitivity" and studies.is_sensitivity(sec):
                return studies.sensitivity_section(sec)
            if key == "plan" and studies.is_plan(sec):
                return studies.plan_section(sec)
    except (TypeError, KeyError, ValueError, AttributeError, IndexError, ZeroDivisionError, OverflowError):
        # a hand-edited or foreign file: shown as it is (bounded), never a crash of the report
        return (f"<p class='warn'>This {escape(key)} section does not have the layout 'handeye {escape(key)}' "
                "writes; it is shown as it is.</p>" + _generic(sec, key=key))
    return _generic(sec, key=key)


def _planned_poses(data: dict):
    """:func:`studies.planned_poses`, or None for a plan section without the expected layout."""
    try:
        with np.errstate(all="ignore"):
            return studies.planned_poses(data)
    except (TypeError, KeyError, ValueError, AttributeError, IndexError):
        return None


def render_report(data: dict, *, title: str | None = None, thumbnails=()) -> str:
    """The report as one HTML string (self-contained, offline).

    ``thumbnails``: overlay thumbnails of a calibration from images
    (:func:`handeye.vision.pipeline.overlay_thumbnails`), embedded in its image section.
    """
    setup = data.get("setup", "?").replace("_", "-")
    how = {True: " + maximum-likelihood refinement", False: " (closed form)"}.get(data.get("refined"), "")
    title = title or f"handeye calibration report: {setup}, {data.get('method', '?')}{how}"
    res = data["residuals"]
    rej_idx, rej_html = _rejected(data)
    body = [f"<h1>{escape(title)}</h1>",
            f"<p class='muted'>{data.get('n_stations', '?')} stations, {data.get('n_motions', '?')} motions "
            f"({escape(str(data.get('pairing', '?')))} pairing). Conventions: "
            f"{escape(data.get('conventions', {}).get('transform', 'parent_T_child'))}; translations in metres, "
            "quaternions x, y, z, w (scalar last).</p>"]
    if data.get("inputs"):
        body.append("<p class='muted'>inputs: " + ", ".join(f"{escape(k)}: <code>{escape(str(v))}</code>"
                                                           for k, v in data["inputs"].items()) + "</p>")
    body += ["<h2 id='result'>Result</h2>", _pose_table(data), "<h2 id='uncertainty'>Uncertainty</h2>", _uncertainty(data)]
    body += ["<h2 id='residuals'>Per-station residuals</h2>",
             f"<p class='muted'>{escape(res.get('definition', ''))} Stations are counted from 1.</p>",
             svg.bar_chart(res["rotation_deg"]["per_station"], title="rotation residual", unit="deg",
                           svg_id="residual-rot", highlight=rej_idx, rms=res["rotation_deg"]["rms"]),
             svg.bar_chart(res["translation_mm"]["per_station"], title="translation residual", unit="mm",
                           svg_id="residual-trans", highlight=rej_idx, rms=res["translation_mm"]["rms"])]
    with np.errstate(all="ignore"):
        scene, info = _scene(data)
    body.append("<h2 id='frames'>Frames (3D)</h2>")
    if scene:
        plan_note = (" The orange dashed line and frames are the plan's chosen poses (labelled in the order to "
                     "visit, from 1), with their lines of sight to the target." if info.get("planned") else "")
        body.append("<p class='muted'>Orthographic view in the robot base frame; axes x red, y green, z blue; "
                    "the grey dashed line is the gripper's path through the recorded stations; the grey outline "
                    "is the target board (not to scale), whose z axis points into the board, away from the camera."
                    f"{plan_note} Turn the view: "
                    "azimuth <input id='azimuth' type='range' min='-180' max='180' value='-50'> elevation "
                    "<input id='elevation' type='range' min='-89' max='89' value='25'></p>" + scene)
        body.append(f"<script type='application/json' id='scene-data'>{json.dumps(info)}</script>")
    else:
        body.append("<p class='muted'>The result holds no samples, so the stations cannot be drawn.</p>")
    if data.get("cross_validation"):
        body += ["<h2 id='cross-validation'>Leave-one-out cross-validation</h2>", _cross_validation(data["cross_validation"])]
    body += ["<h2 id='rejected-stations'>Rejected stations</h2>", rej_html]
    warn = data.get("warnings") or []
    body += ["<h2 id='diagnostics'>Diagnostics</h2>", _generic(data.get("diagnostics", {}), key="diagnostics")]
    body.append("<ul>" + "".join(f"<li class='warn'>{escape(w)}</li>" for w in warn) + "</ul>" if warn
                else "<p class='ok'>No warnings.</p>")
    if "images" in data or "reprojection" in data:
        body += ["<h2 id='images'>Images</h2>", _study("images", {k: data[k] for k in ("images", "reprojection", "target",
                                                                                       "stations", "notes") if k in data},
                                                       data, thumbnails)]
    for key, head in (("timesync", "Time alignment"), ("doctor", "Convention doctor"),
                      ("sensitivity", "Sensitivity"), ("plan", "Motion plan")):
        if key in data:
            body += [f"<h2 id='{key}'>{head}</h2>", _study(key, data[key])]
    other = {k: v for k, v in data.items() if k not in KNOWN}
    if other:
        body += ["<h2 id='other'>Other sections</h2>", _generic(other, key="other")]
    return ("<!DOCTYPE html>\n<html lang='en'><head><meta charset='utf-8'>"
            f"<meta name='viewport' content='width=device-width,initial-scale=1'><title>{escape(title)}</title>"
            f"<style>{CSS}</style></head><body>" + "\n".join(body) + f"<script>{JS}</script></body></html>\n")


def write_report(data: dict, path, *, protect=()) -> None:
    """Render and write the report atomically."""
    from ..io.atomic import atomic_write

    atomic_write(path, render_report(data), protect=protect)
