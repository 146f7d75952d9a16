"""The terrain heightfield format shared by terrain_gen (writer), the G1 MuJoCo
builder (hfield attachment) and the env's depth ray caster (reader).

File format: an ``.npz`` with
- ``heights``: float32 ``[ny, nx]``, metres; row ``j`` is y, column ``i`` is x;
- ``resolution``: float, metres per cell (same along x and y);
- ``origin``: float64 ``[2]``, world (x, y) of the centre of cell ``[0, 0]``.

Cell ``[j, i]`` is centred at ``origin + (i, j) * resolution``. Heights between
cell centres are bilinear. Pits (gaps) are negative heights.
"""

from __future__ import annotations

import io
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np


@dataclass(frozen=True)
class Heightfield:
    """A 2.5D terrain height grid in world coordinates."""

    heights: np.ndarray
    """float32 [ny, nx] terrain height in metres."""
    resolution: float
    """Cell size in metres."""
    origin: tuple[float, float] = (0.0, 0.0)
    """World (x, y) of the centre of cell [0, 0]."""

    def __post_init__(self) -> None:
        h = np.asarray(self.heights)
        if h.ndim != 2 or min(h.shape) < 2:
            raise ValueError(f"heights: expected a 2-D grid of at least 2x2, got shape {h.shape}")
        if not np.all(np.isfinite(h)):
            raise ValueError("heights: contains NaN or inf")
        if not self.resolution > 0:
            raise ValueError(f"resolution: must be > 0, got {self.resolution}")
        object.__setattr__(self, "heights", np.ascontiguousarray(h, dtype=np.float32))
        object.__setattr__(self, "origin", (float(self.origin[0]), float(self.origin[1])))

    @property
    def shape(self) -> tuple[int, int]:
        """(ny, nx)."""
        return self.heights.shape  # type: ignore[return-value]

    @property
    def size_xy(self) -> tuple[float, float]:
        """Extent in metres between the first and last cell centres, (x, y)."""
        ny, nx = self.shape
        return ((nx - 1) * self.resolution, (ny - 1) * self.resolution)

    @property
    def center_xy(self) -> tuple[float, float]:
        """World (x, y) of the grid's centre."""
        sx, sy = self.size_xy
        return (self.origin[0] + sx / 2, self.origin[1] + sy / 2)

    def height_at(self, x: np.ndarray | float, y: np.ndarray | float) -> np.ndarray:
        """Bilinear terrain height at world (x, y); points outside are clamped to the edge."""
        x = np.asarray(x, dtype=np.float64)
        y = np.asarray(y, dtype=np.float64)
        ny, nx = self.shape
        fx = np.clip((x - self.origin[0]) / self.resolution, 0, nx - 1)
        fy = np.clip((y - self.origin[1]) / self.resolution, 0, ny - 1)
        i0 = np.minimum(np.floor(fx).astype(np.int64), nx - 2)
        j0 = np.minimum(np.floor(fy).astype(np.int64), ny - 2)
        tx, ty = fx - i0, fy - j0
        h = self.heights
        top = h[j0, i0] * (1 - tx) + h[j0, i0 + 1] * tx
        bot = h[j0 + 1, i0] * (1 - tx) + h[j0 + 1, i0 + 1] * tx
        return top * (1 - ty) + bot * ty

    def save(self, path: str | Path) -> None:
        """Write the ``.npz`` byte-deterministically (no timestamps in the zip)."""
        # np.savez stamps the current time into the zip; write members with a fixed date instead.
        arrays = {"heights": self.heights, "resolution": np.float64(self.resolution),
                  "origin": np.asarray(self.origin, dtype=np.float64)}
        buf = io.BytesIO()
        with zipfile.ZipFile(buf, "w", zipfile.ZIP_STORED) as zf:
            for name, arr in arrays.items():
                member = io.BytesIO()
                np.lib.format.write_array(member, np.asarray(arr), allow_pickle=False)
                zf.writestr(zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0)), member.getvalue())
        Path(path).write_bytes(buf.getvalue())

    @classmethod
    def load(cls, path: str | Path) -> Heightfield:
        """Read a heightfield written by ``save``; names the file on a bad one."""
        path = Path(path)
        try:
            with np.load(path, allow_pickle=False) as z:
                return cls(z["heights"], float(z["resolution"]), tuple(z["origin"]))
        except (KeyError, ValueError, OSError) as exc:
            raise ValueError(f"{path}: not a valid heightfield file ({exc})") from exc

    @classmethod
    def flat(cls, size: float = 20.0, resolution: float = 0.1, height: float = 0.0) -> Heightfield:
        """A flat square field of side ``size`` centred on the world origin."""
        n = int(round(size / resolution)) + 1
        return cls(np.full((n, n), height, np.float32), resolution, (-size / 2, -size / 2))
