"""numba's threading for the env's kernels (raycast, depth_image): import before their first call.

The workqueue layer is chosen because its workers sleep as soon as a kernel ends; the default
OpenMP layer spins them for milliseconds after each kernel (measured ~2-4 ms of CPU per kernel
here), which takes a core from the MuJoCo batch step that follows. NUMBA_THREADING_LAYER in the
environment still wins.
"""

from __future__ import annotations

import contextlib
import os

import numba

if "NUMBA_THREADING_LAYER" not in os.environ:
    numba.config.THREADING_LAYER = "workqueue"


@contextlib.contextmanager
def numba_threads(n: int):
    """Run the block's numba kernels on ``n`` threads (0 = all), then restore the caller's count."""
    old = numba.get_num_threads()
    numba.set_num_threads(min(n, numba.config.NUMBA_NUM_THREADS) if n > 0 else numba.config.NUMBA_NUM_THREADS)
    try:
        yield
    finally:
        numba.set_num_threads(old)
