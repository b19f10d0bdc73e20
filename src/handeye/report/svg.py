"""Inline SVG plots, generated in Python so the report needs no plotting library and no network."""

from __future__ import annotations

from html import escape

import numpy as np

AXIS_COLORS = ("#d62728", "#2ca02c", "#1f77b4")   # x red, y green, z blue (the RViz convention)


def _nice_max(v: float) -> float:
    if not np.isfinite(v) or v <= 0:
        return 1.0
    e = 10 ** np.floor(np.log10(v))
    for m in (1, 2, 2.5, 5, 10):
        if m * e >= v:
            return float(m * e)
    return float(10 * e)


def bar_chart(values, *, title: str, unit: str, svg_id: str, highlight=(), rms: float | None = None,
              labels=None, width: int = 640, height: int = 220) -> str:
    """Per-station bars; stations in ``highlight`` (rejected; indices from 0) drawn in grey and
    hatched.  Bars are labelled ``labels``, by default the stations counted from 1."""
    v = np.asarray(values, dtype=float)
    n = len(v)
    labels = [str(i + 1) for i in range(n)] if labels is None else [str(x) for x in labels]
    ml, mr, mt, mb = 56, 12, 28, 34
    W, H = width - ml - mr, height - mt - mb
    top = _nice_max(float(np.nanmax(v)) if n else 1.0)
    bw = W / max(n, 1)
    out = [f'<svg id="{svg_id}" class="plot" xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" '
           f'viewBox="0 0 {width} {height}" role="img" aria-label="{escape(title)}">',
           f'<text x="{ml}" y="16" class="title">{escape(title)}</text>']
    for k in range(5):
        y = mt + H - H * k / 4
        out.append(f'<line x1="{ml}" y1="{y:.1f}" x2="{ml + W}" y2="{y:.1f}" class="grid"/>'
                   f'<text x="{ml - 6}" y="{y + 4:.1f}" class="tick" text-anchor="end">{top * k / 4:.3g}</text>')
    hl = set(int(i) for i in highlight)
    for i, val in enumerate(v):
        h = 0.0 if not np.isfinite(val) else H * min(val, top) / top
        cls = "bar rejected" if i in hl else "bar"
        out.append(f'<rect class="{cls}" data-station="{i}" x="{ml + i * bw + 0.15 * bw:.2f}" y="{mt + H - h:.2f}" '
                   f'width="{0.7 * bw:.2f}" height="{h:.2f}"><title>station {escape(labels[i])}: {val:.4g} '
                   f'{escape(unit)}{" (rejected)" if i in hl else ""}</title></rect>')
        if n <= 40 or i % max(1, n // 20) == 0:
            out.append(f'<text x="{ml + (i + 0.5) * bw:.1f}" y="{mt + H + 14}" class="tick" text-anchor="middle">'
                       f'{escape(labels[i])}</text>')
    if rms is not None and np.isfinite(rms):
        y = mt + H - H * min(rms, top) / top
        out.append(f'<line x1="{ml}" y1="{y:.1f}" x2="{ml + W}" y2="{y:.1f}" class="rms"/>'
                   f'<text x="{ml + W}" y="{y - 4:.1f}" class="tick" text-anchor="end">rms {rms:.3g}</text>')
    out.append(f'<text x="{ml + W / 2}" y="{height - 4}" class="tick" text-anchor="middle">station</text>'
               f'<text x="12" y="{mt + H / 2}" class="tick" transform="rotate(-90 12 {mt + H / 2})" '
               f'text-anchor="middle">{escape(unit)}</text></svg>')
    return "".join(out)


def line_chart(xs, ys, *, title: str, svg_id: str, xlabel: str = "", ylabel: str = "",
               width: int = 640, height: int = 220) -> str:
    """A simple polyline plot (sensitivity curves and similar series)."""
    x, y = np.asarray(xs, float), np.asarray(ys, float)
    ml, mr, mt, mb = 56, 12, 28, 34
    W, H = width - ml - mr, height - mt - mb
    x0, x1 = float(np.nanmin(x)), float(np.nanmax(x))
    top = _nice_max(float(np.nanmax(y)))
    sx = W / (x1 - x0) if x1 > x0 else 0.0
    pts = " ".join(f"{ml + (a - x0) * sx:.2f},{mt + H - H * min(b, top) / top:.2f}" for a, b in zip(x, y) if np.isfinite(b))
    ticks = "".join(f'<line x1="{ml}" y1="{mt + H - H * k / 4:.1f}" x2="{ml + W}" y2="{mt + H - H * k / 4:.1f}" class="grid"/>'
                    f'<text x="{ml - 6}" y="{mt + H - H * k / 4 + 4:.1f}" class="tick" text-anchor="end">{top * k / 4:.3g}</text>'
                    for k in range(5))
    return (f'<svg id="{svg_id}" class="plot" xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" '
            f'viewBox="0 0 {width} {height}"><text x="{ml}" y="16" class="title">{escape(title)}</text>{ticks}'
            f'<polyline class="series" points="{pts}"/>'
            f'<text x="{ml}" y="{height - 4}" class="tick">{x0:.3g}</text>'
            f'<text x="{ml + W}" y="{height - 4}" class="tick" text-anchor="end">{x1:.3g}</text>'
            f'<text x="{ml + W / 2}" y="{height - 4}" class="tick" text-anchor="middle">{escape(xlabel)}</text>'
            f'<text x="12" y="{mt + H / 2}" class="tick" transform="rotate(-90 12 {mt + H / 2})" '
            f'text-anchor="middle">{escape(ylabel)}</text></svg>')


def frame_segments(frames: list) -> list:
    """3D segments ``[(p0, p1, color, width, label)]`` for ``(name, T, axis_length)`` triads."""
    segs = []
    for name, T, length in frames:
        o = T[:3, 3]
        for k in range(3):
            segs.append((o.tolist(), (o + length * T[:3, k]).tolist(), AXIS_COLORS[k], 2.0 if length > 0.06 else 1.0,
                         name if k == 0 else ""))
    return segs


def project(points: np.ndarray, azimuth: float, elevation: float) -> np.ndarray:
    """Orthographic view: rotate about z by ``azimuth``, tilt by ``elevation`` (radians); returns
    screen x (right) and y (up)."""
    ca, sa, ce, se = np.cos(azimuth), np.sin(azimuth), np.cos(elevation), np.sin(elevation)
    x, y, z = points[..., 0], points[..., 1], points[..., 2]
    u = ca * x - sa * y
    depth = sa * x + ca * y
    v = ce * z - se * depth
    return np.stack([u, v], -1)


def scene_svg(segments: list, paths: list, *, svg_id: str = "frames-3d", width: int = 640, height: int = 480,
              azimuth: float = np.radians(-50), elevation: float = np.radians(25)) -> str:
    """Orthographic SVG of 3D segments and polylines (``paths``: list of ``(points (K, 3), color)``
    or ``(points, color, css_class)``)."""
    allpts = [np.array([s[0], s[1]]) for s in segments] + [np.asarray(p[0]) for p in paths if len(p[0])]
    P = np.concatenate(allpts) if allpts else np.zeros((1, 3))
    centre = 0.5 * (P.max(0) + P.min(0))
    radius = max(float(np.linalg.norm(P - centre, axis=1).max()), 1e-3)
    scale = 0.45 * min(width, height) / radius

    def to_px(p):
        uv = project(np.asarray(p, float) - centre, azimuth, elevation)
        return np.stack([width / 2 + scale * uv[..., 0], height / 2 - scale * uv[..., 1]], -1)

    out = [f'<svg id="{svg_id}" class="scene" xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" '
           f'viewBox="0 0 {width} {height}" data-centre="{",".join(f"{c:.6g}" for c in centre)}" data-scale="{scale:.6g}">']
    for path in paths:
        pts, color = path[0], path[1]
        cls = f"path {path[2]}" if len(path) > 2 else "path"
        xy = to_px(pts)
        out.append(f'<polyline class="{cls}" stroke="{color}" points="' + " ".join(f"{a:.1f},{b:.1f}" for a, b in xy) + '"/>')
    for k, (a, b, color, w, label) in enumerate(segments):
        (x0, y0), (x1, y1) = to_px(a), to_px(b)
        out.append(f'<line class="axis" data-seg="{k}" x1="{x0:.1f}" y1="{y0:.1f}" x2="{x1:.1f}" y2="{y1:.1f}" '
                   f'stroke="{color}" stroke-width="{w}"/>')
        if label:
            out.append(f'<text class="label" data-seg="{k}" x="{x0 + 4:.1f}" y="{y0 - 4:.1f}">{escape(label)}</text>')
    out.append("</svg>")
    return "".join(out)


SERIES_COLORS = ("#4c78a8", "#f58518", "#54a24b", "#b279a2", "#e45756", "#72b7b2")


def _frame(width: int, height: int, svg_id: str, title: str, cls: str = "plot") -> list:
    return [f'<svg id="{svg_id}" class="{cls}" xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" '
            f'viewBox="0 0 {width} {height}" role="img" aria-label="{escape(title)}">',
            f'<text x="56" y="16" class="title">{escape(title)}</text>']


def _yticks(out: list, ml: int, mt: int, W: float, H: float, lo: float, hi: float, fmt=lambda v: f"{v:.3g}") -> None:
    for k in range(5):
        v = lo + (hi - lo) * k / 4
        y = mt + H - H * k / 4
        out.append(f'<line x1="{ml}" y1="{y:.1f}" x2="{ml + W}" y2="{y:.1f}" class="grid"/>'
                   f'<text x="{ml - 6}" y="{y + 4:.1f}" class="tick" text-anchor="end">{escape(fmt(v))}</text>')


def _legend(out: list, names: list, colors: list, x: float, y: float, dashed=()) -> None:
    for k, (name, color) in enumerate(zip(names, colors)):
        yy = y + 14 * k
        dash = ' stroke-dasharray="4 3"' if name in dashed else ""
        out.append(f'<line x1="{x}" y1="{yy - 4}" x2="{x + 16}" y2="{yy - 4}" style="stroke:{color};stroke-width:3"{dash}/>'
                   f'<text x="{x + 20}" y="{yy}" class="tick">{escape(name)}</text>')


def histogram(edges, counts, *, title: str, unit: str, svg_id: str, markers=(), width: int = 640,
              height: int = 224, ylabel: str = "trials") -> str:
    """A histogram from bin ``edges`` (K + 1) and ``counts`` (K), with vertical ``markers``:
    ``(label, value, color)`` lines such as the median and the 95th percentile."""
    e, c = np.asarray(edges, float), np.asarray(counts, float)
    ml, mr, mt, mb = 56, 12, 42, 34
    W, H = width - ml - mr, height - mt - mb
    top = _nice_max(float(c.max()) if len(c) else 1.0)
    x0, x1 = float(e[0]), float(e[-1]) if e[-1] > e[0] else float(e[0]) + 1.0
    sx = W / (x1 - x0)
    out = _frame(width, height, svg_id, title)
    _yticks(out, ml, mt, W, H, 0.0, top, lambda v: f"{v:.0f}")
    for k in range(len(c)):
        h = H * c[k] / top
        out.append(f'<rect class="bar hist" data-bin="{k}" x="{ml + (e[k] - x0) * sx + 0.5:.2f}" y="{mt + H - h:.2f}" '
                   f'width="{max((e[k + 1] - e[k]) * sx - 1.0, 0.5):.2f}" height="{h:.2f}"><title>{e[k]:.4g}-'
                   f'{e[k + 1]:.4g} {escape(unit)}: {int(c[k])}</title></rect>')
    lx = ml + W
    for label, value, color in reversed(list(markers)):
        if value is None or not np.isfinite(value) or not x0 <= value <= x1:
            continue
        x = ml + (value - x0) * sx
        text = f"{label} {value:.3g}"
        out.append(f'<line class="marker" x1="{x:.1f}" y1="{mt}" x2="{x:.1f}" y2="{mt + H}" stroke="{color}" '
                   f'stroke-width="2" stroke-dasharray="5 3"><title>{escape(text)}</title></line>'
                   f'<text x="{lx:.1f}" y="32" class="tick" text-anchor="end" style="fill:{color}">{escape(text)}</text>'
                   f'<line x1="{lx - 6.2 * len(text) - 22:.1f}" y1="28" x2="{lx - 6.2 * len(text) - 6:.1f}" y2="28" '
                   f'stroke="{color}" stroke-width="2" stroke-dasharray="5 3"/>')
        lx -= 6.2 * len(text) + 34
    for k in range(5):
        v = x0 + (x1 - x0) * k / 4
        out.append(f'<text x="{ml + (v - x0) * sx:.1f}" y="{mt + H + 14}" class="tick" text-anchor="middle">{v:.3g}</text>')
    out.append(f'<text x="{ml + W / 2}" y="{height - 4}" class="tick" text-anchor="middle">{escape(unit)}</text>'
               f'<text x="12" y="{mt + H / 2}" class="tick" transform="rotate(-90 12 {mt + H / 2})" '
               f'text-anchor="middle">{escape(ylabel)}</text></svg>')
    return "".join(out)


def signed_bars(values, *, title: str, unit: str, svg_id: str, labels=None, flagged=(), flag_text: str = "",
                xlabel: str = "station", width: int = 640, height: int = 220) -> str:
    """Bars up (positive, blue) and down (negative, orange) from zero, one per item; items in
    ``flagged`` (e.g. stations without which X is undetermined) are drawn as red full-height
    outlines with ``flag_text``.  ``values`` may hold None for flagged items."""
    v = np.array([np.nan if x is None else float(x) for x in values])
    n = len(v)
    labels = [str(i + 1) for i in range(n)] if labels is None else [str(x) for x in labels]
    ml, mr, mt, mb = 56, 12, 28, 34
    W, H = width - ml - mr, height - mt - mb
    finite = v[np.isfinite(v)]
    vmax = float(max(finite.max(), 0.0)) if len(finite) else 1.0
    vmin = float(min(finite.min(), 0.0)) if len(finite) else 0.0
    step = _nice_max((vmax - vmin) / 4 if vmax > vmin else 0.25)
    hi, lo = step * np.ceil(vmax / step - 1e-9), step * np.floor(vmin / step + 1e-9)
    if hi <= lo:
        hi = lo + step
    sy = H / (hi - lo)
    y0 = mt + hi * sy
    bw = W / max(n, 1)
    out = _frame(width, height, svg_id, title)
    for k in range(int(round((hi - lo) / step)) + 1):
        val = lo + k * step
        y = y0 - val * sy
        out.append(f'<line x1="{ml}" y1="{y:.1f}" x2="{ml + W}" y2="{y:.1f}" class="grid"/>'
                   f'<text x="{ml - 6}" y="{y + 4:.1f}" class="tick" text-anchor="end">{val:.3g}</text>')
    out.append(f'<line x1="{ml}" y1="{y0:.1f}" x2="{ml + W}" y2="{y0:.1f}" stroke="#444"/>')
    fl = set(int(i) for i in flagged)
    for i, val in enumerate(v):
        x = ml + i * bw + 0.15 * bw
        if i in fl:
            out.append(f'<rect class="bar flagged" data-item="{i}" x="{x:.2f}" y="{mt}" width="{0.7 * bw:.2f}" '
                       f'height="{H}" fill="none" stroke="#b42318" stroke-dasharray="3 2"><title>{escape(xlabel)} '
                       f'{escape(labels[i])}: {escape(flag_text)}</title></rect>')
            continue
        if not np.isfinite(val):
            continue
        h = abs(val) * sy
        cls = "bar pos" if val >= 0 else "bar neg"
        out.append(f'<rect class="{cls}" data-item="{i}" x="{x:.2f}" y="{(y0 - h if val >= 0 else y0):.2f}" '
                   f'width="{0.7 * bw:.2f}" height="{h:.2f}"><title>{escape(xlabel)} {escape(labels[i])}: '
                   f'{val:+.4g} {escape(unit)}</title></rect>')
    step = max(1, n // 25)
    for i in range(0, n, step):
        out.append(f'<text x="{ml + (i + 0.5) * bw:.1f}" y="{mt + H + 14}" class="tick" text-anchor="middle">'
                   f'{escape(labels[i])}</text>')
    out.append(f'<text x="{ml + W / 2}" y="{height - 4}" class="tick" text-anchor="middle">{escape(xlabel)}</text>'
               f'<text x="12" y="{mt + H / 2}" class="tick" transform="rotate(-90 12 {mt + H / 2})" '
               f'text-anchor="middle">{escape(unit)}</text></svg>')
    return "".join(out)


def grouped_bars(categories, series: dict, *, title: str, unit: str, svg_id: str, width: int = 480,
                 height: int = 210) -> str:
    """Bars grouped by category (e.g. axes x, y, z), one colour per series, with a legend."""
    names = list(series)
    vals = np.array([[np.nan if v is None else float(v) for v in series[k]] for k in names])
    ml, mr, mt, mb = 56, 150, 28, 34
    W, H = width - ml - mr, height - mt - mb
    top = _nice_max(float(np.nanmax(vals)) if np.isfinite(vals).any() else 1.0)
    gw = W / max(len(categories), 1)
    bw = 0.8 * gw / max(len(names), 1)
    out = _frame(width, height, svg_id, title)
    _yticks(out, ml, mt, W, H, 0.0, top)
    colors = [SERIES_COLORS[k % len(SERIES_COLORS)] for k in range(len(names))]
    for g, cat in enumerate(categories):
        for s, name in enumerate(names):
            val = vals[s, g]
            if not np.isfinite(val):
                continue
            h = H * min(val, top) / top
            out.append(f'<rect class="gbar" x="{ml + g * gw + 0.1 * gw + s * bw:.2f}" y="{mt + H - h:.2f}" '
                       f'width="{0.9 * bw:.2f}" height="{h:.2f}" style="fill:{colors[s]}"><title>{escape(str(cat))}, '
                       f'{escape(name)}: {val:.4g} {escape(unit)}</title></rect>')
        out.append(f'<text x="{ml + (g + 0.5) * gw:.1f}" y="{mt + H + 14}" class="tick" text-anchor="middle">'
                   f'{escape(str(cat))}</text>')
    _legend(out, names, colors, ml + W + 10, mt + 10)
    out.append(f'<text x="12" y="{mt + H / 2}" class="tick" transform="rotate(-90 12 {mt + H / 2})" '
               f'text-anchor="middle">{escape(unit)}</text></svg>')
    return "".join(out)


def lines_chart(xs, series: dict, *, title: str, svg_id: str, xlabel: str = "", ylabel: str = "",
                dashed=(), width: int = 640, height: int = 230) -> str:
    """Several series over the same x values (ticks at the values), with point markers and a legend."""
    x = np.asarray(xs, float)
    names = list(series)
    Y = np.array([[np.nan if v is None else float(v) for v in series[k]] for k in names])
    ml, mr, mt, mb = 56, 170, 28, 34
    W, H = width - ml - mr, height - mt - mb
    x0, x1 = float(np.nanmin(x)), float(np.nanmax(x))
    sx = W / (x1 - x0) if x1 > x0 else 0.0
    top = _nice_max(float(np.nanmax(Y)) if np.isfinite(Y).any() else 1.0)
    out = _frame(width, height, svg_id, title)
    _yticks(out, ml, mt, W, H, 0.0, top)
    colors = [SERIES_COLORS[k % len(SERIES_COLORS)] for k in range(len(names))]
    for s, name in enumerate(names):
        ok = np.isfinite(Y[s])
        px = ml + (x - x0) * sx if sx else np.full_like(x, ml + W / 2)
        py = mt + H - H * np.minimum(Y[s], top) / top
        dash = ' stroke-dasharray="5 3"' if name in dashed else ""
        pts = " ".join(f"{a:.2f},{b:.2f}" for a, b in zip(px[ok], py[ok]))
        out.append(f'<polyline class="line" points="{pts}" style="fill:none;stroke:{colors[s]};stroke-width:2"{dash}/>')
        for a, b, xv, yv in zip(px[ok], py[ok], x[ok], Y[s][ok]):
            out.append(f'<circle cx="{a:.2f}" cy="{b:.2f}" r="3" fill="{colors[s]}"><title>{escape(name)} at '
                       f'{xv:.4g}: {yv:.4g}</title></circle>')
    for xv in x:
        out.append(f'<text x="{(ml + (xv - x0) * sx) if sx else ml + W / 2:.1f}" y="{mt + H + 14}" class="tick" '
                   f'text-anchor="middle">{xv:.4g}</text>')
    _legend(out, names, colors, ml + W + 10, mt + 10, dashed)
    out.append(f'<text x="{ml + W / 2}" y="{height - 4}" class="tick" text-anchor="middle">{escape(xlabel)}</text>'
               f'<text x="12" y="{mt + H / 2}" class="tick" transform="rotate(-90 12 {mt + H / 2})" '
               f'text-anchor="middle">{escape(ylabel)}</text></svg>')
    return "".join(out)


def _range(lo: float, hi: float) -> tuple[float, float, float]:
    """Round axis limits around ``lo..hi`` and their tick step (4 or 5 ticks)."""
    if not (np.isfinite(lo) and np.isfinite(hi)):
        lo, hi = 0.0, 1.0
    if hi <= lo:
        lo, hi = lo - 0.5 * max(abs(lo), 1e-9), hi + 0.5 * max(abs(hi), 1e-9)
    step = _nice_max((hi - lo) / 4)
    return step * np.floor(lo / step + 1e-9), step * np.ceil(hi / step - 1e-9), step


def curve_chart(xs, ys, *, title: str, svg_id: str, xlabel: str, ylabel: str, marker=None, width: int = 640,
                height: int = 230) -> str:
    """A curve over a signed x range with signed y values (ticks on both axes), and an optional
    ``marker = (label, x, std)``: a vertical line at ``x`` with a band of +-``std`` around it
    (e.g. the clock offset found and its standard error on the correlation curve)."""
    x, y = np.asarray(xs, float), np.asarray(ys, float)
    ok = np.isfinite(x) & np.isfinite(y)
    x, y = x[ok], y[ok]
    ml, mr, mt, mb = 56, 12, 28, 38
    W, H = width - ml - mr, height - mt - mb
    x0, x1, xstep = _range(float(x.min()), float(x.max())) if len(x) else (0.0, 1.0, 0.25)
    y0, y1, ystep = _range(float(y.min()), float(y.max())) if len(y) else (0.0, 1.0, 0.25)

    def px(v):
        return ml + (v - x0) / (x1 - x0) * W

    def py(v):
        return mt + H - (v - y0) / (y1 - y0) * H

    out = _frame(width, height, svg_id, title)
    for k in range(int(round((y1 - y0) / ystep)) + 1):
        v = y0 + k * ystep
        out.append(f'<line x1="{ml}" y1="{py(v):.1f}" x2="{ml + W}" y2="{py(v):.1f}" class="grid"/>'
                   f'<text x="{ml - 6}" y="{py(v) + 4:.1f}" class="tick" text-anchor="end">{v:.3g}</text>')
    for k in range(int(round((x1 - x0) / xstep)) + 1):
        v = x0 + k * xstep
        out.append(f'<text x="{px(v):.1f}" y="{mt + H + 14}" class="tick" text-anchor="middle">{v:.3g}</text>')
    if marker is not None:
        label, value, std = marker
        if value is not None and np.isfinite(value) and x0 <= value <= x1:
            s = float(std) if std is not None and np.isfinite(std) else 0.0
            a, b = px(max(value - s, x0)), px(min(value + s, x1))
            out.append(f'<rect class="band" x="{a:.2f}" y="{mt}" width="{max(b - a, 1.0):.2f}" height="{H}" '
                       f'style="fill:#e45756;fill-opacity:.2"><title>{escape(label)} +- {s:.4g}</title></rect>'
                       f'<line class="marker" x1="{px(value):.1f}" y1="{mt}" x2="{px(value):.1f}" y2="{mt + H}" '
                       f'stroke="#b42318" stroke-width="2" stroke-dasharray="5 3"/>'
                       f'<text x="{min(px(value) + 4, ml + W - 4):.1f}" y="{mt + 12}" class="tick" '
                       f'text-anchor="{"start" if px(value) < ml + 0.7 * W else "end"}" style="fill:#b42318">'
                       f'{escape(label)}</text>')
    pts = " ".join(f"{px(a):.2f},{py(b):.2f}" for a, b in zip(x, y))
    out.append(f'<polyline class="series" points="{pts}"/>'
               f'<text x="{ml + W / 2}" y="{height - 4}" class="tick" text-anchor="middle">{escape(xlabel)}</text>'
               f'<text x="12" y="{mt + H / 2}" class="tick" transform="rotate(-90 12 {mt + H / 2})" '
               f'text-anchor="middle">{escape(ylabel)}</text></svg>')
    return "".join(out)


def timeline(times, *, title: str, svg_id: str, labels=None, unit: str = "s", width: int = 640,
             height: int = 110) -> str:
    """Events on a time axis (e.g. the stations' capture times): one tick per event, labelled
    ``labels`` (default counted from 1), thinned when there are many."""
    t = np.asarray(times, float)
    n = len(t)
    labels = [str(i + 1) for i in range(n)] if labels is None else [str(v) for v in labels]
    ml, mr, mt = 56, 12, 30
    W = width - ml - mr
    y = mt + 24
    t0, t1, step = _range(float(np.nanmin(t)), float(np.nanmax(t))) if n else (0.0, 1.0, 0.25)

    def px(v):
        return ml + (v - t0) / (t1 - t0) * W

    out = _frame(width, height, svg_id, title)
    out.append(f'<line x1="{ml}" y1="{y}" x2="{ml + W}" y2="{y}" stroke="#444"/>')
    for k in range(int(round((t1 - t0) / step)) + 1):
        v = t0 + k * step
        out.append(f'<line x1="{px(v):.1f}" y1="{y}" x2="{px(v):.1f}" y2="{y + 4}" stroke="#444"/>'
                   f'<text x="{px(v):.1f}" y="{y + 16}" class="tick" text-anchor="middle">{v:.4g}</text>')
    every = max(1, n // 30)
    for i, v in enumerate(t):
        if not np.isfinite(v):
            continue
        out.append(f'<line class="event" data-item="{i}" x1="{px(v):.2f}" y1="{y - 10}" x2="{px(v):.2f}" '
                   f'y2="{y}" stroke="#4c78a8" stroke-width="2"><title>station {escape(labels[i])}: '
                   f'{v:.6g} {escape(unit)}</title></line>')
        if i % every == 0:
            out.append(f'<text x="{px(v):.1f}" y="{y - 13}" class="tick" text-anchor="middle">'
                       f'{escape(labels[i])}</text>')
    out.append(f'<text x="{ml + W / 2}" y="{height - 4}" class="tick" text-anchor="middle">time [{escape(unit)}]'
               '</text></svg>')
    return "".join(out)
