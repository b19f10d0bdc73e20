"""A self-contained HTML report of a calibration result: one file, no network, no CDN.

Everything is inline: CSS, SVG plots drawn in Python (:mod:`handeye.report.svg`), and a short
script that lets the 3D view be turned (the static SVG is complete without it).  Sections:
the result (X and Z, frames, units, uncertainty when the result holds one), per-station
residual plots, a 3D view of the base, gripper, camera and target frames, rejected stations
and why, motion diagnostics and warnings, and any ``timesync``, ``doctor``, ``sensitivity`` or
``plan`` sections of the result.

Input is the result dict (:func:`handeye.io.read_result`, or ``Calibration.to_dict()``).
"""

from __future__ import annotations

import json
from html import escape

import numpy as np

from .. import se3
from . import svg

__all__ = ["render_report", "write_report"]

KNOWN = {"handeye_result", "conventions", "setup", "method", "pairing", "n_stations", "n_motions", "X", "Z",
         "residuals", "diagnostics", "warnings", "samples", "inputs", "frame_names", "uncertainty",
         "covariance", "rejected", "outliers", "timesync", "doctor", "sensitivity", "plan"}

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


def _generic(obj, depth: int = 0, key: str = "x") -> str:
    """Nested dicts/lists as tables; long numeric lists as line charts."""
    if isinstance(obj, dict):
        rows = "".join(f"<tr><th>{escape(str(k))}</th><td>{_generic(v, depth + 1, f'{key}-{k}')}</td></tr>"
                       for k, v in obj.items())
        return f"<table>{rows}</table>"
    if isinstance(obj, list):
        if obj and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in obj):
            if len(obj) > 8:
                safe = "".join(c if c.isalnum() else "-" for c in key)
                return svg.line_chart(np.arange(len(obj)), obj, title=key.split("-")[-1], svg_id=f"plot-{safe}",
                                      width=520, height=160)
            return ", ".join(_fmt(float(v)) for v in obj)
        if obj and all(isinstance(v, dict) for v in obj):
            cols = list(dict.fromkeys(k for v in obj for k in v))
            head = "".join(f"<th>{escape(str(c))}</th>" for c in cols)
            body = "".join("<tr>" + "".join(f"<td>{_generic(v.get(c, ''), depth + 1)}</td>" for c in cols) + "</tr>"
                           for v in obj)
            return f"<table><tr>{head}</tr>{body}</table>"
        return "<br>".join(_generic(v, depth + 1) for v in obj)
    return _fmt(obj)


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


def _uncertainty(data: dict) -> str:
    u = data.get("uncertainty")
    known = isinstance(u, dict) and all(
        isinstance(u.get(k), dict) and "std_rotation_deg" in u[k] for k in ("X", "Z") if k in u) and "X" in u
    if known:
        parts = [_uncertainty_block(f"{k} = {data[k]['name']}", u[k]) for k in ("X", "Z") if k in u]
        model = u.get("noise_model") or {}
        if model:
            parts.append(f"<p>Noise model: {escape(str(model.get('model', '')))}; level "
                         f"{escape(str(model.get('level', u.get('noise_level', ''))))}.</p>")
        return "".join(parts)
    parts = []
    for k in ("uncertainty", "covariance"):
        if k in data:
            parts.append(_generic(data[k], key=k))
    if not parts:
        return "<p class='muted' id='no-uncertainty'>The result holds no uncertainty estimate.</p>"
    return "".join(parts)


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
        def number(r):   # stations are numbered from 1 for people; the file holds 0-based indices
            i = r.get("station", r.get("index", ""))
            return i + 1 if isinstance(i, int) and base == 0 else i

        base = (rej or {}).get("station_index_base", 0) if isinstance(rej, dict) else 0
        body = "".join(f"<tr><td class='num'>{escape(str(number(r)))}</td>"
                       f"<td>{escape(str(r.get('kind', '')))}</td><td>{escape(str(r.get('reason', '')))}</td></tr>"
                       for r in items)
        table = f"<table><tr><th>station</th><th>kind</th><th>reason</th></tr>{body}</table>"
    else:
        table = _generic(items, key="rejected")
    return idx, f"<div id='rejected'>{head}{table}</div>"


def _scene(data: dict) -> tuple[str, dict] | tuple[None, None]:
    smp = data.get("samples")
    if not smp:
        return None, None
    rows = np.asarray(smp["base_T_gripper"], float)
    G = se3.make(se3.matrix_from_quat(rows[:, 3:]), rows[:, :3])
    X, Z = np.array(data["X"]["matrix"], float), np.array(data["Z"]["matrix"], float)
    names = data.get("frame_names") or {}

    def nm(role):
        return names.get(role, role)

    if data["setup"] == "eye_in_hand":
        cams, targets = G @ X, [Z]
    else:
        cams, targets = [X], G @ Z
    pos = np.concatenate([G[:, :3, 3], np.asarray(cams)[:, :3, 3], np.asarray(targets)[:, :3, 3], np.zeros((1, 3))])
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
    segs = svg.frame_segments(frames)
    paths = [(G[:, :3, 3], "#555")]
    out = svg.scene_svg(segs, paths)
    P = np.concatenate([np.array([s[0], s[1]]) for s in segs] + [G[:, :3, 3]])
    centre = 0.5 * (P.max(0) + P.min(0))
    radius = max(float(np.linalg.norm(P - centre, axis=1).max()), 1e-3)
    info = {"segments": [[s[0], s[1]] for s in segs], "paths": [p.tolist() for p, _ in paths],
            "centre": centre.tolist(), "scale": 0.45 * 480 / radius, "width": 640, "height": 480}
    return out, info


def render_report(data: dict, *, title: str | None = None) -> str:
    """The report as one HTML string (self-contained, offline)."""
    setup = data.get("setup", "?").replace("_", "-")
    title = title or f"handeye calibration report: {setup}, {data.get('method', '?')}"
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
             f"<p class='muted'>{escape(res.get('definition', ''))}</p>",
             svg.bar_chart(res["rotation_deg"]["per_station"], title="rotation residual", unit="deg",
                           svg_id="residual-rot", highlight=rej_idx, rms=res["rotation_deg"]["rms"]),
             svg.bar_chart(res["translation_mm"]["per_station"], title="translation residual", unit="mm",
                           svg_id="residual-trans", highlight=rej_idx, rms=res["translation_mm"]["rms"])]
    scene, info = _scene(data)
    body.append("<h2 id='frames'>Frames (3D)</h2>")
    if scene:
        body.append("<p class='muted'>Orthographic view in the robot base frame; axes x red, y green, z blue; "
                    "the dashed line is the gripper's path through the stations. Turn the view: "
                    "azimuth <input id='azimuth' type='range' min='-180' max='180' value='-50'> elevation "
                    "<input id='elevation' type='range' min='-89' max='89' value='25'></p>" + scene)
        body.append(f"<script type='application/json' id='scene-data'>{json.dumps(info)}</script>")
    else:
        body.append("<p class='muted'>The result holds no samples, so the stations cannot be drawn.</p>")
    body += ["<h2 id='rejected-stations'>Rejected stations</h2>", rej_html]
    warn = data.get("warnings") or []
    body += ["<h2 id='diagnostics'>Diagnostics</h2>", _generic(data.get("diagnostics", {}), key="diagnostics")]
    body.append("<ul>" + "".join(f"<li class='warn'>{escape(w)}</li>" for w in warn) + "</ul>" if warn
                else "<p class='ok'>No warnings.</p>")
    for key, head in (("timesync", "Time alignment"), ("doctor", "Convention doctor"),
                      ("sensitivity", "Sensitivity"), ("plan", "Motion plan")):
        if key in data:
            body += [f"<h2 id='{key}'>{head}</h2>", _generic(data[key], key=key)]
    other = {k: v for k, v in data.items() if k not in KNOWN}
    if other:
        body += ["<h2 id='other'>Other sections</h2>", _generic(other, key="other")]
    return ("<!DOCTYPE html>\n<html lang='en'><head><meta charset='utf-8'>"
            f"<meta name='viewport' content='width=device-width,initial-scale=1'><title>{escape(title)}</title>"
            f"<style>{CSS}</style></head><body>" + "\n".join(body) + f"<script>{JS}</script></body></html>\n")


def write_report(data: dict, path, *, protect=()) -> None:
    """Render and write the report atomically."""
    from ..io.results import atomic_write

    atomic_write(path, render_report(data), protect=protect)
