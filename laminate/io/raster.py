"""Triangles to pixels: an orthographic projection and a depth-buffered rasteriser in numpy.

A preview picture of a sheet of hundreds of panels holds hundreds of thousands of
triangles; matplotlib's 3D axes sort them one by one in Python (a painter's algorithm,
wrong wherever long triangles cross) and took tens of seconds.  Here every triangle is
cut into the pixel rows it covers and every row into its pixels, all as array
operations; the nearest surface wins each pixel through a depth buffer (exact where a
painter's order is not), and the picture is drawn at a multiple of its size and
reduced, which smooths its edges.

>>> import numpy as np
>>> tri = np.array([[[0.0, 0.0], [8.0, 0.0], [0.0, 8.0]]])
>>> ids, depth = rasterize(tri, np.zeros((1, 3)), 8, 8)
>>> int((ids >= 0).sum())   # the pixels whose centres lie inside: 7 + 6 + ... + 1
28
"""

from __future__ import annotations

import math

import numpy as np

_CHUNK = 1 << 18  # candidate pixels per pass: bounds the memory (a few tens of MB) whatever the picture
_ROWS = 1 << 15  # (triangle, row) pairs per pass: a few MB; fewer passes cost less Python per triangle


def view_axes(elevation_deg: float, azimuth_deg: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The screen's right and up directions and the direction towards the eye (world, unit),
    for an eye at ``elevation`` above the x-y plane and ``azimuth`` from +x (degrees,
    matplotlib's convention)."""
    e, a = math.radians(elevation_deg), math.radians(azimuth_deg)
    eye = np.array([math.cos(e) * math.cos(a), math.cos(e) * math.sin(a), math.sin(e)])
    right = np.array([-math.sin(a), math.cos(a), 0.0])
    up = np.cross(eye, right)
    return right, up / np.linalg.norm(up), eye


def rasterize(xy: np.ndarray, depth: np.ndarray, width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    """Which triangle (index, -1 for none) is nearest at each pixel, and its depth.

    ``xy`` (n, 3, 2) are the triangles' corners in pixels (x right, y down, a pixel's
    centre at ``+0.5``), ``depth`` (n, 3) their distances (smaller is nearer).  Returns
    two (height, width) arrays.
    """
    n = len(xy)
    zbuf = np.full(width * height, np.inf, dtype=np.float32)
    ids = np.full(width * height, -1, dtype=np.int32)
    if n == 0:
        return ids.reshape(height, width), zbuf.reshape(height, width)
    x, y = xy[..., 0].astype(float), xy[..., 1].astype(float)  # the planes in double precision
    # Depth is linear in screen position (orthographic): its plane per triangle.
    area = (x[:, 1] - x[:, 0]) * (y[:, 2] - y[:, 0]) - (x[:, 2] - x[:, 0]) * (y[:, 1] - y[:, 0])
    keep = np.abs(area) > 1e-12
    tri = np.flatnonzero(keep)
    x, y, z, area = x[keep], y[keep], depth[keep].astype(float), area[keep]
    dzx = ((z[:, 1] - z[:, 0]) * (y[:, 2] - y[:, 0]) - (z[:, 2] - z[:, 0]) * (y[:, 1] - y[:, 0])) / area
    dzy = ((x[:, 1] - x[:, 0]) * (z[:, 2] - z[:, 0]) - (x[:, 2] - x[:, 0]) * (z[:, 1] - z[:, 0])) / area
    z0 = z[:, 0] - dzx * x[:, 0] - dzy * y[:, 0]
    # Corners by height: a (top) .. c (bottom); rows whose centre lies in [ya, yc).
    order = np.argsort(y, axis=1)
    ys = np.take_along_axis(y, order, 1)
    xs = np.take_along_axis(x, order, 1)
    r0 = np.clip(np.ceil(ys[:, 0] - 0.5), 0, height).astype(np.int64)
    r1 = np.clip(np.ceil(ys[:, 2] - 0.5), 0, height).astype(np.int64)  # exclusive
    rows = np.maximum(r1 - r0, 0)
    start = 0
    bounds = np.cumsum(rows)
    while start < len(tri):
        # As many triangles as keep this pass's rows (and so, roughly, its pixels) bounded.
        stop = int(np.searchsorted(bounds, (bounds[start - 1] if start else 0) + _ROWS, side="right"))
        stop = max(stop, start + 1)
        _pass(slice(start, stop), tri, xs, ys, r0, rows, dzx, dzy, z0, width, zbuf, ids)
        start = stop
    return ids.reshape(height, width), zbuf.reshape(height, width)


def _pass(part: slice, tri: np.ndarray, xs: np.ndarray, ys: np.ndarray, r0: np.ndarray, rows: np.ndarray,
          dzx: np.ndarray, dzy: np.ndarray, z0: np.ndarray, width: int, zbuf: np.ndarray, ids: np.ndarray) -> None:
    """Rasterise triangles ``part`` into the buffers (the nearest kept)."""
    k = np.arange(part.start, part.stop)
    count = rows[k]
    if not count.sum():
        return
    t = np.repeat(k, count)  # one entry per (triangle, row)
    first = np.repeat(np.cumsum(count) - count, count)
    row = r0[t] + (np.arange(len(t)) - first)
    yc = row + 0.5
    xa, xb, xc = xs[t, 0], xs[t, 1], xs[t, 2]
    ya, yb, yy = ys[t, 0], ys[t, 1], ys[t, 2]
    # The long edge a-c, and a-b above b or b-c below it.
    x_long = xa + (xc - xa) * (yc - ya) / np.where(yy > ya, yy - ya, 1.0)
    upper = yc < yb
    x_short = np.where(upper, xa + (xb - xa) * (yc - ya) / np.where(yb > ya, yb - ya, 1.0),
                       xb + (xc - xb) * (yc - yb) / np.where(yy > yb, yy - yb, 1.0))
    lo = np.clip(np.ceil(np.minimum(x_long, x_short) - 0.5), 0, width).astype(np.int64)
    hi = np.clip(np.ceil(np.maximum(x_long, x_short) - 0.5), 0, width).astype(np.int64)
    span = np.maximum(hi - lo, 0)
    # Per row: the depth at its first pixel and the step along it, the first pixel's index
    # and the triangle, so each pixel costs an add and a few gathers.
    d0 = (z0[t] + dzx[t] * (lo + 0.5) + dzy[t] * yc).astype(np.float32)
    step = dzx[t].astype(np.float32)
    start = (row * width + lo).astype(np.int64)
    owner = tri[t].astype(np.int32)
    done = 0
    ends = np.cumsum(span)
    while done < len(t):  # the pixels of the rows, a chunk at a time
        stop = max(int(np.searchsorted(ends, (ends[done - 1] if done else 0) + _CHUNK, side="right")), done + 1)
        s = span[done:stop]
        if s.sum():
            r = np.repeat(np.arange(done, stop), s)
            offs = np.arange(len(r), dtype=np.int64) - np.repeat(np.cumsum(s) - s, s)
            d = d0[r] + step[r] * offs.astype(np.float32)
            pix = start[r] + offs
            np.minimum.at(zbuf, pix, d)
            win = d <= zbuf[pix]
            ids[pix[win]] = owner[r[win]]
        done = stop


__all__ = ["rasterize", "view_axes"]
