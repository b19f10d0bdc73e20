"""The report's sensitivity and plan sections: tables and plots, not key/value dumps.

Input is the plain data that ``handeye sensitivity -o`` (:meth:`SensitivityResult.to_dict`, plus
``sweeps``) and ``handeye plan choose|next --report`` (:meth:`PlanChoice.to_dict`) or
``handeye plan evaluate -o`` (:meth:`PlanEvaluation.to_dict`) write.  Stations and candidates
are counted from 1 in everything drawn, as in the rest of the report.  :func:`planned_poses`
gives the chosen robot poses, and the X and Z they were planned with, to the report's 3D view.
"""

from __future__ import annotations

from html import escape

import numpy as np

from .. import se3
from ..errors import HandEyeError
from ..motions import robot_poses
from . import svg

_AXES = ("x", "y", "z")
#: Marker colours of the histograms: median, 95th percentile, first-order prediction.
MEDIAN_COLOR, P95_COLOR, PREDICTED_COLOR = "#222222", "#b42318", "#2ca02c"


def _num(v, fmt: str = ".4g") -> str:
    if v is None:
        return "-"
    try:
        return f"<span class='num'>{float(v):{fmt}}</span>"
    except (TypeError, ValueError):
        return escape(str(v))


def _row(head: str, cells) -> str:
    return f"<tr><th>{head}</th>" + "".join(f"<td>{c}</td>" for c in cells) + "</tr>"


def _is_list(v, n=None) -> bool:
    return isinstance(v, list) and (n is None or len(v) == n) and all(
        isinstance(x, (int, float)) and not isinstance(x, bool) for x in v)


def _noise_table(noise: dict, table_id: str) -> str:
    rows = []
    for key, label, unit in (("robot_rot_deg", "robot rotation", "deg"), ("robot_trans_mm", "robot translation", "mm"),
                             ("sensor_rot_deg", "sensor rotation", "deg"), ("sensor_trans_mm", "sensor translation", "mm")):
        v = noise.get(key)
        if _is_list(v, 3):
            rows.append(_row(f"{label} [{unit}]", [_num(x) for x in v]))
    if not rows:
        return ""
    note = f"<p class='muted'>{escape(str(noise['frames']))}</p>" if noise.get("frames") else ""
    return (f"<table id='{table_id}'><tr><th>noise (1 sigma per station)</th><th>x</th><th>y</th><th>z</th></tr>"
            + "".join(rows) + f"</table>{note}")


def _diagnostics_table(diag: dict, table_id: str) -> str:
    if not isinstance(diag, dict) or "axis_spread_deg" not in diag:
        return ""
    cells = [("motions", diag.get("n_motions"), "d"), ("rotating", diag.get("n_rotating"), "d"),
             ("smallest angle [deg]", diag.get("angle_min_deg"), ".3g"),
             ("median angle [deg]", diag.get("angle_median_deg"), ".3g"),
             ("largest angle [deg]", diag.get("angle_max_deg"), ".3g"),
             ("axis spread [deg]", diag.get("axis_spread_deg"), ".3g"),
             ("largest angle between axes [deg]", diag.get("max_axis_angle_deg"), ".3g")]
    head = "".join(f"<th>{escape(k)}</th>" for k, v, _ in cells if v is not None)
    body = "".join(f"<td>{_num(v, f)}</td>" for k, v, f in cells if v is not None)
    warn = "".join(f"<li class='warn'>{escape(str(w))}</li>" for w in diag.get("warnings") or [])
    return (f"<table id='{table_id}'><tr>{head}</tr><tr>{body}</tr></table>" + (f"<ul>{warn}</ul>" if warn else ""))


# --------------------------------------------------------------------------------------------
# sensitivity


def is_sensitivity(sec) -> bool:
    return isinstance(sec, dict) and isinstance(sec.get("rotation_deg"), dict) and isinstance(
        sec.get("translation_mm"), dict)


def _error_table(sec: dict) -> str:
    cols = [c for c in ("median", "mean", "p90", "p95", "p99", "max") if c in sec["rotation_deg"]]
    pred = sec.get("prediction") or {}
    head = "".join(f"<th>{c}</th>" for c in cols) + ("<th>first-order median</th>" if pred else "")
    rows = []
    for key, label, pk in (("rotation_deg", "rotation error of X [deg]", "median_rot_deg"),
                           ("translation_mm", "translation error of X [mm]", "median_trans_mm")):
        cells = [_num(sec[key].get(c)) for c in cols] + ([_num(pred.get(pk))] if pred else [])
        rows.append(_row(label, cells))
    return f"<table id='sensitivity-errors'><tr><th></th>{head}</tr>{''.join(rows)}</table>"


def _histograms(sec: dict) -> str:
    hist = sec.get("histogram") or {}
    pred = sec.get("prediction") or {}
    out = []
    for key, what, unit, pk in (("rotation_deg", "rotation", "deg", "median_rot_deg"),
                                ("translation_mm", "translation", "mm", "median_trans_mm")):
        h = hist.get(key) or {}
        if not (_is_list(h.get("edges")) and _is_list(h.get("counts")) and len(h["edges"]) == len(h["counts"]) + 1):
            continue
        st = sec[key]
        markers = [("median", st.get("median"), MEDIAN_COLOR), ("p95", st.get("p95"), P95_COLOR)]
        if pred.get(pk) is not None:
            markers.append(("first-order median", pred[pk], PREDICTED_COLOR))
        out.append(svg.histogram(h["edges"], h["counts"], title=f"{what} error of X over {sec.get('trials', '?')} trials",
                                 unit=unit, svg_id=f"sensitivity-hist-{what[:3]}", markers=markers))
    if not out:
        return ("<p class='muted'>This sensitivity file holds no error histogram (written by an older handeye); "
                "the percentiles above describe the distribution.</p>")
    return "".join(out)


def _per_axis(sec: dict) -> str:
    pa = sec.get("per_axis") or {}
    pred = sec.get("prediction") or {}
    out, rows = [], []
    for key, what, unit, pk in (("rotation_deg", "rotation", "deg", "std_rot_deg"),
                                ("translation_mm", "translation", "mm", "std_trans_mm")):
        axes = pa.get(key) or {}
        mc = [axes.get(a, {}).get("std") for a in _AXES]
        if any(v is None for v in mc):
            continue
        series = {"Monte Carlo": mc}
        if _is_list(pred.get(pk), 3):
            series["first order"] = pred[pk]
        rows += [_row(f"{what} std [{unit}], {name}", [_num(v) for v in vals]) for name, vals in series.items()]
        out.append(svg.grouped_bars(list(_AXES), series, title=f"{what} error of X per axis (std)", unit=unit,
                                    svg_id=f"sensitivity-axes-{what[:3]}"))
    if not rows:
        return ""
    frame = escape(str(sec.get("error_definition", "")))
    return (f"<h3>Per axis</h3><p class='muted'>{frame}</p><table id='sensitivity-per-axis'><tr><th></th>"
            + "".join(f"<th>{a}</th>" for a in _AXES) + "</tr>" + "".join(rows) + "</table>"
            + "<div class='plots'>" + "".join(out) + "</div>")


def _index_base(sec: dict) -> int:
    """The base of the stored station numbers (0 unless the file says ``station_index_base: 1``)."""
    return 1 if sec.get("station_index_base") == 1 else 0


#: At most this many stations are charted: a study file's station numbers (or its n_stations)
#: are data, and a damaged or hostile one must not make the report allocate a chart of 10^9 bars.
MAX_CHART_STATIONS = 10_000


def _by_station(rows: list, sec: dict) -> tuple[dict, int]:
    """Rows keyed by their 0-based station index, and the number of stations charted.

    Stations are counted by the section's ``n_stations`` when it is a plausible count, else
    by the largest station index; rows outside ``[0, MAX_CHART_STATIONS)`` (or beyond a
    plausible ``n_stations``) are not charted."""
    base = _index_base(sec)
    n_sec = sec.get("n_stations")
    n_sec = n_sec if isinstance(n_sec, int) and not isinstance(n_sec, bool) and 0 < n_sec <= MAX_CHART_STATIONS else None
    limit = n_sec or MAX_CHART_STATIONS
    by = {r["station"] - base: r for r in rows if 0 <= r["station"] - base < limit}
    n = n_sec or max([0] + [i + 1 for i in by])
    return by, n


def _influence(sec: dict) -> str:
    infl = [r for r in sec.get("influence") or [] if isinstance(r, dict) and isinstance(r.get("station"), int)]
    if not infl:
        return ""
    by, n = _by_station(infl, sec)
    one = 1 - _index_base(sec)
    essential = [s for s, r in by.items() if r.get("essential")]
    out = ["<h3>Per-station influence (leave one out)</h3>",
           "<p class='muted'>How much larger the median error of X gets without each station (stations counted "
           "from 1): above zero the station helps, at or below zero it does not. Stations without which X is not "
           "determined are outlined in red.</p>"]
    for key, what in (("influence_rot", "rotation"), ("influence_trans", "translation")):
        vals = [None if s not in by or by[s].get(key) is None else 100.0 * by[s][key] for s in range(n)]
        out.append(svg.signed_bars(vals, title=f"{what}: error increase without the station", unit="%",
                                   svg_id=f"sensitivity-influence-{what[:3]}", flagged=essential,
                                   flag_text="essential: without it X is not determined"))
    worst = [r for r in infl if not r.get("essential")][:3]
    if worst:
        out.append("<p>Least useful: " + ", ".join(
            f"station {r['station'] + one} (rotation {100 * r['influence_rot']:+.1f}%, translation "
            f"{100 * r['influence_trans']:+.1f}%)" for r in worst) + ".</p>")
    if essential:
        out.append("<p class='warn'>Essential: " + ", ".join(f"station {s + 1}" for s in sorted(essential))
                   + " (without it X is not determined).</p>")
    return "".join(out)


def _data_influence(sec: dict) -> str:
    rows = [r for r in sec.get("data_influence") or [] if isinstance(r, dict) and isinstance(r.get("station"), int)]
    if not rows:
        return ""
    by, n = _by_station(rows, sec)
    out = ["<h3>Influence on the recorded data</h3><p class='muted'>How far X moves when each station is left out "
           "of the actual measurements (stations counted from 1).</p>"]
    for key, what, unit in (("change_rot_deg", "rotation", "deg"), ("change_trans_mm", "translation", "mm")):
        vals = [float(by[s][key]) if s in by and by[s].get(key) is not None else 0.0 for s in range(n)]
        out.append(svg.bar_chart(vals, title=f"change of X ({what}) without the station", unit=unit,
                                 svg_id=f"sensitivity-data-influence-{what[:3]}", labels=list(range(1, n + 1))))
    return "".join(out)


def _sweeps(sec: dict) -> str:
    out = []
    for k, sw in enumerate(sec.get("sweeps") or []):
        rows = [r for r in sw.get("rows") or [] if isinstance(r, dict) and "value" in r] if isinstance(sw, dict) else []
        if not rows:
            continue
        x = [float(r["value"]) for r in rows]
        label = str(sw.get("parameter", sw.get("sweep", "value")))
        out.append(f"<h3>Sweep: {escape(label)}</h3><p class='muted'>{escape(str(sw.get('description', '')))}; "
                   f"{escape(str(sw.get('trials', '?')))} trials per value, {escape(str(sw.get('pairing', '')))} "
                   "pairing.</p>")
        for what, unit, key in (("rotation", "deg", "rot_deg"), ("translation", "mm", "trans_mm")):
            series = {"median (Monte Carlo)": [r.get(f"median_{key}") for r in rows],
                      "p90 (Monte Carlo)": [r.get(f"p90_{key}") for r in rows],
                      "median (first order)": [r.get(f"predicted_median_{key}") for r in rows]}
            out.append(svg.lines_chart(x, series, title=f"{what} error of X", svg_id=f"sensitivity-sweep-{k}-{what[:3]}",
                                       xlabel=label, ylabel=unit, dashed=("median (first order)",)))
        body = "".join(
            "<tr>" + f"<td>{_num(r['value'])}</td>" + (
                "<td colspan='6' class='bad'>degenerate (X not determined)</td>" if r.get("degenerate") else
                "".join(f"<td>{_num(r.get(c))}</td>" for c in ("median_rot_deg", "p90_rot_deg", "predicted_median_rot_deg",
                                                              "median_trans_mm", "p90_trans_mm",
                                                              "predicted_median_trans_mm"))) + "</tr>"
            for r in rows)
        out.append(f"<table class='sweep' id='sensitivity-sweep-{k}'><tr><th>{escape(label)}</th><th>median rot [deg]</th>"
                   "<th>p90 rot [deg]</th><th>first-order median rot [deg]</th><th>median trans [mm]</th>"
                   f"<th>p90 trans [mm]</th><th>first-order median trans [mm]</th></tr>{body}</table>")
    return "".join(out)


def sensitivity_section(sec: dict) -> str:
    """HTML of a sensitivity study (module docstring)."""
    head = (f"<p>{escape(str(sec.get('setup', '?')).replace('_', '-'))}, method {escape(str(sec.get('method', '?')))}, "
            f"{escape(str(sec.get('n_stations', '?')))} stations, {escape(str(sec.get('n_motions', '?')))} motions "
            f"({escape(str(sec.get('pairing', '?')))} pairing), {escape(str(sec.get('trials', '?')))} Monte Carlo "
            f"trials (seed {escape(str(sec.get('seed')))}).</p>")
    g = sec.get("given")
    if sec.get("dof") == 4 and isinstance(g, dict):
        head += (f"<p class='warn' id='sensitivity-given'><b>Given, not estimated</b> (4-axis robot, the 4-DOF closed "
                 f"form): {escape(str(g.get('what', 'the position of X along the robot axis')))} = "
                 f"{_num(g.get('camera_z_m'), '.6f')} m (the assumed X has {_num(g.get('assumed_z_m'), '.6f')} m). "
                 "The translation error is the part perpendicular to the robot's axis.</p>")
    parts = [f"<div id='sensitivity-study'>{head}", _noise_table(sec.get("noise") or {}, "sensitivity-noise"),
             "<h3>Error of X</h3>", _error_table(sec), _histograms(sec), _per_axis(sec), _influence(sec),
             _data_influence(sec), _sweeps(sec)]
    if isinstance(sec.get("diagnostics"), dict):
        parts += ["<h3>Motions</h3>", _diagnostics_table(sec["diagnostics"], "sensitivity-diagnostics")]
    parts.append("</div>")
    return "".join(parts)


# --------------------------------------------------------------------------------------------
# plan


def is_plan(sec) -> bool:
    return isinstance(sec, dict) and ("handeye_plan" in sec or "handeye_plan_evaluation" in sec)


def _poses(rows) -> np.ndarray | None:
    try:
        a = np.asarray(rows, dtype=float)
    except (TypeError, ValueError):
        return None
    if a.ndim != 2 or a.shape[1] != 7 or not len(a):
        return None
    from ..errors import PoseError

    try:        # the one quaternion-row parser
        return se3.poses_from_quat_rows(a)
    except PoseError:
        return None


def _matrix(d) -> np.ndarray | None:
    try:
        m = np.asarray((d or {}).get("matrix"), dtype=float)
    except (TypeError, ValueError, AttributeError):
        return None
    return m if m.shape == (4, 4) and np.isfinite(m).all() else None


def planned_poses(data: dict) -> dict | None:
    """The plan's chosen ``base_T_gripper`` ``(k, 4, 4)`` with the assumed X, Z and setup, for the 3D
    view; None when the report has no plan with poses."""
    sec = data.get("plan")
    if not is_plan(sec):
        return None
    G = _poses((sec.get("poses") or {}).get("chosen"))
    if G is None:
        return None
    ass = sec.get("assumed") or {}
    return {"G": G, "X": _matrix(ass.get("X")), "Z": _matrix(ass.get("Z")),
            "setup": sec.get("setup", data.get("setup", "eye_in_hand"))}


def _chosen_table(sec: dict) -> str:
    G = _poses((sec.get("poses") or {}).get("chosen"))
    if G is None:
        return ""
    idx = sec.get("chosen_candidates") or []
    ass = sec.get("assumed") or {}
    X, Z = _matrix(ass.get("X")), _matrix(ass.get("Z"))
    C = None
    if X is not None and Z is not None:
        try:
            C = se3.inv(X) @ robot_poses(G, sec.get("setup", "eye_in_hand"), inverse=True) @ Z
        except HandEyeError:             # a foreign file's unknown setup: the table without C
            C = None
    rpy = np.degrees(_rpy(G[:, :3, :3]))
    rows = []
    for k in range(len(G)):
        cand = f"{int(idx[k]) + 1}" if k < len(idx) and isinstance(idx[k], int) else "-"
        cells = [cand] + [_num(v, ".4f") for v in G[k, :3, 3]] + [_num(v, ".1f") for v in rpy[k]]
        if C is not None:
            cells += [_num(np.linalg.norm(C[k, :3, 3]), ".3f"),
                      _num(np.degrees(np.arccos(np.clip(C[k, 2, 2], -1, 1))), ".1f")]
        rows.append(_row(str(k + 1), cells))
    extra = "<th>camera-target distance [m]</th><th>view angle [deg]</th>" if C is not None else ""
    note = ("<p class='muted'>Robot poses base_T_gripper in the order to visit (counted from 1; candidate numbers "
            "counted from 1); roll, pitch, yaw are fixed-axis x, y, z angles (R = Rz(yaw) Ry(pitch) Rx(roll)). "
            "The view angle is between the optical axis and the board's normal, from the assumed X and Z. The "
            "chosen poses are drawn in orange in the 3D view (<a href='#frames'>Frames</a>).</p>")
    return (note + "<table id='plan-poses'><tr><th>#</th><th>candidate</th><th>x [m]</th><th>y [m]</th><th>z [m]</th>"
            f"<th>roll [deg]</th><th>pitch [deg]</th><th>yaw [deg]</th>{extra}</tr>" + "".join(rows) + "</table>")


def _rpy(R: np.ndarray) -> np.ndarray:
    """Fixed-axis x, y, z angles (roll, pitch, yaw), radians, ``R = Rz(yaw) Ry(pitch) Rx(roll)``."""
    return se3.rpy_from_matrix(R)


def _evaluation(ev: dict) -> str:
    if not isinstance(ev, dict):
        return ""
    verdict = "DEGENERATE" if ev.get("degenerate") else "ok" if ev.get("ok") else "weak"
    cls = "bad" if verdict == "DEGENERATE" else "ok" if verdict == "ok" else "warn"
    out = [f"<h3>Evaluation</h3><p id='plan-verdict' class='{cls}'>{escape(verdict)}: "
           f"{escape(str(ev.get('n_stations', '?')))} stations, "
           + ("4-axis robot (dof=4, X's z given), " if ev.get("dof") == 4 else
              f"{escape(str(ev.get('n_motions', '?')))} motions, ")
           + f"method {escape(str(ev.get('method', '?')))}.</p>"]
    expl = ev.get("explanations") or []
    if expl:
        out.append("<ul id='plan-explanations'>" + "".join(f"<li>{escape(str(e))}</li>" for e in expl) + "</ul>")
    pred = ev.get("prediction") or {}
    bound = ev.get("ml_bound") or {}
    if pred:
        out.append(f"<p>Predicted error of X (first order, {escape(str(pred.get('method', '')))}): median rotation "
                   f"{_num(pred.get('median_rot_deg'))} deg, median translation {_num(pred.get('median_trans_mm'))} mm. "
                   f"<span class='muted'>{escape(str(ev.get('axes_frame', '')))}</span></p>")
        rows, plots = [], []
        for what, unit, pk in (("rotation", "deg", "std_rot_deg"), ("translation", "mm", "std_trans_mm")):
            series = {}
            if _is_list(pred.get(pk), 3):
                series["solver, first order"] = pred[pk]
            if _is_list(bound.get(pk), 3):
                series["ML bound (Cramer-Rao)"] = bound[pk]
            if not series:
                continue
            rows += [_row(f"{what} std [{unit}], {name}", [_num(v) for v in vals]) for name, vals in series.items()]
            plots.append(svg.grouped_bars(list(_AXES), series, title=f"predicted {what} std of X per axis", unit=unit,
                                          svg_id=f"plan-std-{what[:3]}"))
        if rows:
            out.append("<table id='plan-per-axis'><tr><th></th>" + "".join(f"<th>{a}</th>" for a in _AXES) + "</tr>"
                       + "".join(rows) + "</table><div class='plots'>" + "".join(plots) + "</div>")
    if isinstance(ev.get("diagnostics"), dict):
        out += ["<h3>Motions of the plan</h3>", _diagnostics_table(ev["diagnostics"], "plan-diagnostics")]
    return "".join(out)


def plan_section(sec: dict) -> str:
    """HTML of a plan (a choice of poses with its evaluation, or an evaluation alone)."""
    if "handeye_plan_evaluation" in sec and "handeye_plan" not in sec:
        return f"<div id='plan-study'>{_evaluation(sec)}</div>"
    k = len(sec.get("chosen_candidates") or [])
    what = "next pose" if sec.get("n_recorded") else "poses"
    head = (f"<p>Chose {k} {what} of {escape(str(sec.get('n_eligible_in_bounds', '?')))} eligible candidates "
            f"({escape(str(sec.get('n_candidates', '?')))} given), criterion {escape(str(sec.get('criterion', '?')))} "
            f"(value {_num(sec.get('criterion_value'))}), {escape(str(sec.get('exchanges', 0)))} exchanges"
            + (f", after {escape(str(sec['n_recorded']))} recorded stations" if sec.get("n_recorded") else "") + ".</p>")
    back = sec.get("n_back_of_target")
    if back:
        head += (f"<p class='muted'>{escape(str(back))} candidates inside the bounds would not see the front of the "
                 f"target and were skipped ({escape(str(sec.get('target_convention', '')))}).</p>")
    warn = "".join(f"<li class='warn'>{escape(str(w))}</li>" for w in sec.get("warnings") or [])
    return (f"<div id='plan-study'>{head}" + (f"<ul>{warn}</ul>" if warn else "") + _chosen_table(sec)
            + _evaluation(sec.get("evaluation")) + "</div>")
