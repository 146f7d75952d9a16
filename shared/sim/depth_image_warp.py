"""``depth_image.process_depth`` as Warp kernels (the warp backend's depth processing, on the device).

Same steps in the same order, fed with the same torch random draws: edge artifacts, dropout, Gaussian
noise, clamp (``noisy``); the separable 3x3 blur with replicated edges (``blur_rows``, then
``finish``'s columns); normalisation to [0, 1] and the 0-1 frame latency (``finish``). One thread per
pixel; the numba kernel's per-env scratch rows are the ``noisy`` and ``rows`` buffers here.
"""

from __future__ import annotations

import warp as wp

from shared.sim.depth_image import BLUR_TAPS

_WL = wp.constant(wp.float32(BLUR_TAPS[0]))
_WC = wp.constant(wp.float32(BLUR_TAPS[1]))
_WR = wp.constant(wp.float32(BLUR_TAPS[2]))


@wp.kernel
def noisy(raw: wp.array3d[wp.float32], uniform: wp.array4d[wp.float32], normal: wp.array3d[wp.float32],
          edge_prob: wp.float32, edge_threshold: wp.float32, drop_prob: wp.float32, noise_std: wp.float32,
          near: wp.float32, far: wp.float32, out: wp.array3d[wp.float32]):
    """out[n, y, x]: raw depth with edge artifacts, dropout and Gaussian noise, clamped to [near, far]."""
    n, y, x = wp.tid()
    rows = raw.shape[1]
    cols = raw.shape[2]
    v = raw[n, y, x]
    if edge_prob > 0.0:
        jump = wp.max(wp.max(wp.abs(v - raw[n, wp.max(y - 1, 0), x]), wp.abs(v - raw[n, wp.min(y + 1, rows - 1), x])),
                      wp.max(wp.abs(v - raw[n, y, wp.max(x - 1, 0)]), wp.abs(v - raw[n, y, wp.min(x + 1, cols - 1)])))
        if jump > edge_threshold and uniform[n, 0, y, x] < edge_prob:
            v = far
    if drop_prob > 0.0 and uniform[n, 1, y, x] < drop_prob:
        v = far
    if noise_std > 0.0:
        v += noise_std * normal[n, y, x]
    out[n, y, x] = wp.min(wp.max(v, near), far)


@wp.kernel
def blur_rows(d: wp.array3d[wp.float32], blur: int, out: wp.array3d[wp.float32]):
    """out: d blurred along each row (edges replicated), or d itself without blur."""
    n, y, x = wp.tid()
    if blur == 0:
        out[n, y, x] = d[n, y, x]
        return
    cols = d.shape[2]
    out[n, y, x] = _WL * d[n, y, wp.max(x - 1, 0)] + _WC * d[n, y, x] + _WR * d[n, y, wp.min(x + 1, cols - 1)]


@wp.kernel
def finish(h: wp.array3d[wp.float32], blur: int, near: wp.float32, far: wp.float32, delayed: wp.array[wp.bool],
           previous: wp.array3d[wp.float32], out: wp.array3d[wp.float32]):
    """out: column blur, normalisation to [0, 1], latency (a delayed env reads ``previous``); previous = new."""
    n, y, x = wp.tid()
    rows = h.shape[1]
    v = h[n, y, x]
    if blur != 0:
        v = _WL * h[n, wp.max(y - 1, 0), x] + _WC * v + _WR * h[n, wp.min(y + 1, rows - 1), x]
    img = wp.min(wp.max((v - near) / (far - near), 0.0), 1.0)
    if delayed[n]:
        out[n, y, x] = previous[n, y, x]
    else:
        out[n, y, x] = img
    previous[n, y, x] = img
