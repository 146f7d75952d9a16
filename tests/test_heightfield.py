"""shared.heightfield: the terrain grid format."""

from __future__ import annotations

import numpy as np
import pytest

from shared.heightfield import Heightfield


def test_bilinear_and_roundtrip(tmp_path) -> None:
    h = np.zeros((3, 4), np.float32)
    h[:, 2:] = 1.0  # a step between x = 1 and x = 2 (resolution 1, origin 0)
    hf = Heightfield(h, 1.0, (0.0, 0.0))
    assert hf.size_xy == (3.0, 2.0)
    np.testing.assert_allclose(hf.height_at([0.0, 1.5, 1.25, 3.0, 99.0], [0.0, 1.0, 2.0, 2.0, 0.0]),
                               [0.0, 0.5, 0.25, 1.0, 1.0])
    p = tmp_path / "t.npz"
    hf.save(p)
    back = Heightfield.load(p)
    assert back.resolution == 1.0 and back.origin == (0.0, 0.0)
    np.testing.assert_array_equal(back.heights, h)
    hf.save(tmp_path / "u.npz")
    assert p.read_bytes() == (tmp_path / "u.npz").read_bytes()


def test_bad_input(tmp_path) -> None:
    with pytest.raises(ValueError, match="heights: contains NaN"):
        Heightfield(np.full((2, 2), np.nan), 0.1)
    with pytest.raises(ValueError, match="resolution: must be > 0"):
        Heightfield(np.zeros((2, 2)), 0.0)
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not a zip")
    with pytest.raises(ValueError, match="bad.npz: not a valid heightfield"):
        Heightfield.load(bad)
