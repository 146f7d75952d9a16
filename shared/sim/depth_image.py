"""Raw depth (m) -> the policy's depth image, for all envs in one numba pass (FACTS §3).

Per pixel, in order: stereo-shadow edge artifacts (a pixel with a 4-neighbour more than
``edge_threshold`` away reads ``far`` with probability ``edge_prob``), dropout holes (``far``
with probability ``drop_prob``), Gaussian noise (``noise_std`` m), clamp to [near, far]; then the
3x3 Gaussian blur (sigma 1, edges replicated), normalisation to [0, 1] (near -> 0, far -> 1) and
the 0-1 frame latency (a delayed env sees the previous image). A probability or std of 0 switches
that model off. The random draws come in from torch (the env's generator), so a seed reproduces
an image exactly.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from shared.sim import numba_threads  # noqa: F401  (threading layer, before any kernel runs)

BLUR_SIGMA = 1.0
"""Sigma (px) of the 3x3 Gaussian blur."""
_SIDE = math.exp(-1.0 / (2 * BLUR_SIGMA**2))
BLUR_TAPS = (_SIDE / (1 + 2 * _SIDE), 1 / (1 + 2 * _SIDE), _SIDE / (1 + 2 * _SIDE))
"""Normalised 1D taps (left, centre, right); the 3x3 kernel is their outer product."""


@numba.njit(parallel=True, fastmath=True, cache=True)
def process_depth(raw, uniform, normal, edge_prob, edge_threshold, drop_prob, noise_std, near, far, blur,
                  delayed, previous, out):
    """Fill out [N, H, W] float32 with the processed images of raw [N, H, W] (m); update previous.

    uniform [N, 2, H, W] (edge, dropout draws in [0, 1)) and normal [N, H, W] (N(0, 1)) are read
    only where their model is on; delayed [N] bool selects ``previous`` [N, H, W] (the last
    undelayed image, overwritten with the new one) as the output.
    """
    n_env, rows, cols = raw.shape
    span = far - near
    wl, wc, wr = BLUR_TAPS
    for n in numba.prange(n_env):
        d = np.empty((rows, cols), np.float32)
        for y in range(rows):
            for x in range(cols):
                v = raw[n, y, x]
                if edge_prob > 0:
                    jump = max(abs(v - raw[n, max(y - 1, 0), x]), abs(v - raw[n, min(y + 1, rows - 1), x]),
                               abs(v - raw[n, y, max(x - 1, 0)]), abs(v - raw[n, y, min(x + 1, cols - 1)]))
                    if jump > edge_threshold and uniform[n, 0, y, x] < edge_prob:
                        v = far
                if drop_prob > 0 and uniform[n, 1, y, x] < drop_prob:
                    v = far
                if noise_std > 0:
                    v += noise_std * normal[n, y, x]
                d[y, x] = min(max(v, near), far)
        if blur:  # separable: rows, then columns, edges replicated
            h = np.empty((rows, cols), np.float32)
            for y in range(rows):
                for x in range(cols):
                    h[y, x] = wl * d[y, max(x - 1, 0)] + wc * d[y, x] + wr * d[y, min(x + 1, cols - 1)]
            for y in range(rows):
                for x in range(cols):
                    d[y, x] = wl * h[max(y - 1, 0), x] + wc * h[y, x] + wr * h[min(y + 1, rows - 1), x]
        late = delayed[n]
        for y in range(rows):
            for x in range(cols):
                img = min(max((d[y, x] - near) / span, 0.0), 1.0)
                out[n, y, x] = previous[n, y, x] if late else img
                previous[n, y, x] = img
