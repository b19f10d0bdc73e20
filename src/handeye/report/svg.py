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
              width: int = 640, height: int = 220) -> str:
    """Per-station bars; stations in ``highlight`` (rejected) drawn in grey and hatched."""
    v = np.asarray(values, dtype=float)
    n = len(v)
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
                   f'width="{0.7 * bw:.2f}" height="{h:.2f}"><title>station {i + 1}: {val:.4g} {escape(unit)}'
                   f'{" (rejected)" if i in hl else ""}</title></rect>')
        if n <= 40 or i % max(1, n // 20) == 0:
            out.append(f'<text x="{ml + (i + 0.5) * bw:.1f}" y="{mt + H + 14}" class="tick" text-anchor="middle">{i + 1}</text>')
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
    """Orthographic SVG of 3D segments and polylines (``paths``: list of (points (K, 3), color))."""
    allpts = [np.array([s[0], s[1]]) for s in segments] + [np.asarray(p) for p, _ in paths if len(p)]
    P = np.concatenate(allpts) if allpts else np.zeros((1, 3))
    centre = 0.5 * (P.max(0) + P.min(0))
    radius = max(float(np.linalg.norm(P - centre, axis=1).max()), 1e-3)
    scale = 0.45 * min(width, height) / radius

    def to_px(p):
        uv = project(np.asarray(p, float) - centre, azimuth, elevation)
        return np.stack([width / 2 + scale * uv[..., 0], height / 2 - scale * uv[..., 1]], -1)

    out = [f'<svg id="{svg_id}" class="scene" xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" '
           f'viewBox="0 0 {width} {height}" data-centre="{",".join(f"{c:.6g}" for c in centre)}" data-scale="{scale:.6g}">']
    for pts, color in paths:
        xy = to_px(pts)
        out.append(f'<polyline class="path" stroke="{color}" points="' + " ".join(f"{a:.1f},{b:.1f}" for a, b in xy) + '"/>')
    for k, (a, b, color, w, label) in enumerate(segments):
        (x0, y0), (x1, y1) = to_px(a), to_px(b)
        out.append(f'<line class="axis" data-seg="{k}" x1="{x0:.1f}" y1="{y0:.1f}" x2="{x1:.1f}" y2="{y1:.1f}" '
                   f'stroke="{color}" stroke-width="{w}"/>')
        if label:
            out.append(f'<text class="label" data-seg="{k}" x="{x0 + 4:.1f}" y="{y0 - 4:.1f}">{escape(label)}</text>')
    out.append("</svg>")
    return "".join(out)
