"""Typed params of the terrain_gen stage, validated on load.

Defaults are the Project Instinct parkour ranges (FACTS §4). Every ``(min, max)``
range marked "by difficulty" is interpolated ``min + d * (max - min)`` with
``d = row / (num_rows - 1)``; horizontal sizes are snapped to whole cells when baked.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from shared.config import ConfigError, require

TERRAIN_TYPES: tuple[str, ...] = (
    "boxes",
    "walk_over_obstacles",
    "climb_slope",
    "rough_ground",
    "up_stairs",
    "climb_down",
    "down_stairs",
    "climb_up",
    "gaps_crossing",
)
"""The paper's nine terrain types, in the paper's table order (config keys)."""

DISPLAY_NAMES: dict[str, str] = {
    "boxes": "Boxes",
    "walk_over_obstacles": "Walk Over Obstacles",
    "climb_slope": "Climb Slope",
    "rough_ground": "Rough ground",
    "up_stairs": "Up Stairs",
    "climb_down": "Climb Down",
    "down_stairs": "Down stairs",
    "climb_up": "Climb Up",
    "gaps_crossing": "Gaps Crossing",
}
"""Type key -> the name the paper's tables use."""

FAMILY: dict[str, str] = {
    "boxes": "boxes",
    "walk_over_obstacles": "obstacles",
    "climb_slope": "slope",
    "rough_ground": "rough",
    "up_stairs": "stairs",
    "climb_down": "platforms",
    "down_stairs": "stairs",
    "climb_up": "platforms",
    "gaps_crossing": "gaps",
}
"""Type key -> the FACTS §4 family (and config section) that builds it."""

ASCENDING: dict[str, bool] = {
    "climb_slope": True,
    "up_stairs": True,
    "climb_up": True,
    "down_stairs": False,
    "climb_down": False,
}
"""Pyramid types: True = inverted pyramid (spawn low, ascend outward), False = descend outward."""

G1_FOOT_LENGTH = 0.22
"""Heel-to-toe length of the G1 foot (m); a stair tread shorter than this cannot hold a foot."""

MIN_FEATURE_CELLS = 2
"""A horizontal feature (gap, tread, box) must span at least this many heightfield cells."""


def _check_range(rng: tuple[float, float], key: str, *, positive: bool = False) -> None:
    lo, hi = rng
    require(math.isfinite(lo) and math.isfinite(hi), key, f"must be finite, got {list(rng)}")
    if positive:
        require(lo > 0, key, f"must be > 0, got min {lo}")
    else:
        require(lo >= 0, key, f"must be >= 0, got min {lo}")
    require(lo <= hi, key, f"min {lo} is greater than max {hi}")


@dataclass
class StairsConfig:
    """Up/Down stairs: a square pyramid of steps around a central platform."""

    riser: tuple[float, float] = (0.05, 0.23)
    """Step height (m), by difficulty."""
    tread: float = 0.35
    """Step depth (m); at least the G1 foot length."""
    platform: float = 2.0
    """Side of the flat central spawn platform (m)."""

    def __post_init__(self) -> None:
        _check_range(self.riser, "riser", positive=True)
        require(self.tread > 0, "tread", f"must be > 0, got {self.tread}")
        require(self.tread >= G1_FOOT_LENGTH, "tread",
                f"{self.tread} m is shorter than the G1 foot ({G1_FOOT_LENGTH} m)")
        require(self.platform > 0, "platform", f"must be > 0, got {self.platform}")


@dataclass
class PlatformsConfig(StairsConfig):
    """Climb Up/Down: FACTS' "high platforms", stairs with tall risers and long treads."""

    riser: tuple[float, float] = (0.05, 0.45)
    """Platform step height (m), by difficulty."""
    tread: float = 1.54
    """Depth of each intermediate platform (m)."""
    platform: float = 4.0
    """Side of the central platform (m)."""


@dataclass
class SlopeConfig:
    """Climb Slope: an inverted square pyramid ramp rising from a central platform."""

    slope: tuple[float, float] = (0.0, 0.7)
    """Rise over run, by difficulty."""
    platform: float = 2.0
    """Side of the flat central spawn platform (m)."""

    def __post_init__(self) -> None:
        _check_range(self.slope, "slope")
        require(self.platform > 0, "platform", f"must be > 0, got {self.platform}")


@dataclass
class RoughConfig:
    """Rough ground: fractal Perlin noise, flattened on the spawn and goal patches."""

    amplitude: tuple[float, float] = (0.0, 0.1)
    """Peak |height| of the noise (m), by difficulty."""
    wavelength: float = 1.0
    """Lattice spacing of the coarsest octave (m)."""
    octaves: int = 3
    """Number of octaves; each halves the wavelength and the weight."""
    platform: float = 1.0
    """Side of the flat central spawn patch (m)."""

    def __post_init__(self) -> None:
        _check_range(self.amplitude, "amplitude")
        require(self.wavelength > 0, "wavelength", f"must be > 0, got {self.wavelength}")
        require(self.octaves >= 1, "octaves", f"must be >= 1, got {self.octaves}")
        require(self.platform > 0, "platform", f"must be > 0, got {self.platform}")

    @property
    def finest_wavelength(self) -> float:
        """Wavelength of the last octave (m)."""
        return self.wavelength / 2 ** (self.octaves - 1)


@dataclass
class GapsConfig:
    """Gaps Crossing: concentric square pits around a central platform."""

    width: tuple[float, float] = (0.1, 0.7)
    """Gap width (m), by difficulty."""
    depth: tuple[float, float] = (0.4, 0.6)
    """Pit depth below the walking surface (m), by difficulty."""
    landing: float = 0.9
    """Width of the ground ring between two gaps (m)."""
    platform: float = 2.5
    """Side of the central platform (m)."""

    def __post_init__(self) -> None:
        _check_range(self.width, "width", positive=True)
        _check_range(self.depth, "depth", positive=True)
        require(self.landing > 0, "landing", f"must be > 0, got {self.landing}")
        require(self.platform > 0, "platform", f"must be > 0, got {self.platform}")


@dataclass
class BoxesConfig:
    """Boxes: non-overlapping axis-aligned boxes scattered around the spawn platform."""

    count: int = 20
    """Boxes to place (fewer if the tile is full; the built count is recorded)."""
    size: tuple[float, float] = (0.8, 1.5)
    """Range of each box side (m), drawn uniformly per box."""
    height: tuple[float, float] = (0.05, 0.45)
    """Box height (m), by difficulty."""
    clearance: float = 0.1
    """Minimum free ground between two boxes (m)."""
    platform: float = 1.5
    """Side of the box-free central spawn platform (m)."""

    def __post_init__(self) -> None:
        require(self.count >= 1, "count", f"must be >= 1, got {self.count}")
        _check_range(self.size, "size", positive=True)
        _check_range(self.height, "height", positive=True)
        require(self.clearance > 0, "clearance", f"must be > 0, got {self.clearance}")
        require(self.platform > 0, "platform", f"must be > 0, got {self.platform}")


@dataclass
class ObstaclesConfig(BoxesConfig):
    """Walk Over Obstacles: FACTS' "dense small obstacles", many low small boxes."""

    count: int = 120
    """Obstacles to place."""
    size: tuple[float, float] = (0.3, 0.5)
    """Range of each obstacle side (m)."""
    height: tuple[float, float] = (0.05, 0.2)
    """Obstacle height (m), by difficulty (FACTS gives none; low enough to step over)."""
    clearance: float = 0.1
    """Minimum free ground between two obstacles (m)."""
    platform: float = 1.0
    """Side of the obstacle-free central spawn platform (m)."""


def _default_proportions() -> dict[str, float]:
    return {t: 1.0 for t in TERRAIN_TYPES}


@dataclass
class TerrainGenConfig:
    """The terrain grid: ``num_rows`` difficulty rows x ``num_cols`` type columns of square tiles."""

    seed: int = 0
    """Seed of every random choice (noise, box placement)."""
    tile_size: float = 8.0
    """Side of one square tile (m)."""
    num_rows: int = 10
    """Difficulty rows; row r has d = r / (num_rows - 1) (d = 0 with one row)."""
    num_cols: int = 9
    """Type columns, shared among the types by ``proportions``."""
    proportions: dict[str, float] = field(default_factory=_default_proportions)
    """Terrain type -> relative share of the columns (0 leaves the type out)."""
    border_width: float = 2.0
    """Flat ground around the whole grid (m)."""
    resolution: float = 0.05
    """Heightfield cell size (m)."""
    spawn_patch: float = 1.0
    """Side of the flat square around each spawn point (m)."""
    goal_ring: float = 0.45
    """Width of the flat ring along every tile edge that holds the goals (m)."""
    goal_patch: float = 0.4
    """Side of the flat square around each goal (m); at most ``goal_ring``."""
    stairs: StairsConfig = field(default_factory=StairsConfig)
    """Up Stairs / Down stairs."""
    platforms: PlatformsConfig = field(default_factory=PlatformsConfig)
    """Climb Up / Climb Down."""
    slope: SlopeConfig = field(default_factory=SlopeConfig)
    """Climb Slope."""
    rough: RoughConfig = field(default_factory=RoughConfig)
    """Rough ground."""
    gaps: GapsConfig = field(default_factory=GapsConfig)
    """Gaps Crossing."""
    boxes: BoxesConfig = field(default_factory=BoxesConfig)
    """Boxes."""
    obstacles: ObstaclesConfig = field(default_factory=ObstaclesConfig)
    """Walk Over Obstacles."""

    def __post_init__(self) -> None:
        for key in ("tile_size", "resolution", "border_width", "spawn_patch", "goal_ring", "goal_patch"):
            value = getattr(self, key)
            require(math.isfinite(value) and value > 0, key, f"must be > 0, got {value}")
        require(self.num_rows >= 1, "num_rows", f"must be >= 1, got {self.num_rows}")
        require(self.num_cols >= 1, "num_cols", f"must be >= 1, got {self.num_cols}")
        self._check_proportions()
        self._check_cells()
        require(self.goal_patch <= self.goal_ring, "goal_patch",
                f"{self.goal_patch} m does not fit in the {self.goal_ring} m goal_ring")
        require(self.tile_size - 2 * self.goal_ring > 0, "goal_ring",
                f"two {self.goal_ring} m rings leave nothing of a {self.tile_size} m tile")
        self._check_resolution()
        self._check_features_fit()

    def _check_proportions(self) -> None:
        for name, weight in self.proportions.items():
            if name not in TERRAIN_TYPES:
                raise ConfigError(f"proportions.{name}: unknown terrain type (known: {', '.join(TERRAIN_TYPES)})")
            require(math.isfinite(weight) and weight >= 0, f"proportions.{name}", f"must be >= 0, got {weight}")
        total = sum(self.proportions.values())
        require(total > 0, "proportions", f"must sum to > 0, got {total}")
        used = [t for t in TERRAIN_TYPES if self.proportions.get(t, 0.0) > 0]
        require(len(used) <= self.num_cols, "num_cols",
                f"{self.num_cols} columns cannot hold the {len(used)} types with proportion > 0")

    def _check_cells(self) -> None:
        # Tile edges and the tile centre must fall on cell edges so every feature snaps exactly.
        cells = self.tile_size / self.resolution
        require(abs(cells - round(cells)) < 1e-6 and round(cells) % 2 == 0, "tile_size",
                f"{self.tile_size} m is not an even number of {self.resolution} m cells")
        border = self.border_width / self.resolution
        require(abs(border - round(border)) < 1e-6, "border_width",
                f"{self.border_width} m is not a whole number of {self.resolution} m cells")

    @property
    def types_used(self) -> tuple[str, ...]:
        """Types with a positive proportion, in TERRAIN_TYPES order."""
        return tuple(t for t in TERRAIN_TYPES if self.proportions.get(t, 0.0) > 0)

    @property
    def feature_half(self) -> float:
        """Half-side of the square inside the goal ring where features live (m)."""
        return self.tile_size / 2 - self.goal_ring

    def _check_features_fit(self) -> None:
        # in whole cells, as the builders snap them
        res = self.resolution

        def c(length: float) -> int:
            return max(1, round(length / res))

        fh = math.floor(self.feature_half / res + 1e-6)
        fam = sorted({FAMILY[t] for t in self.types_used})
        where = f"inside the goal ring of a {self.tile_size} m tile (half-side {self.feature_half:g} m)"
        for name in fam:
            sec = getattr(self, name)
            require(c(sec.platform / 2) <= fh, f"{name}.platform", f"{sec.platform} m platform does not fit {where}")
            require(self.spawn_patch <= sec.platform + 1e-9, "spawn_patch",
                    f"{self.spawn_patch} m is larger than the {sec.platform} m {name}.platform")
        for name in ("stairs", "platforms"):
            if name in fam:
                sec = getattr(self, name)
                require(c(sec.platform / 2) + c(sec.tread) <= fh, f"{name}.tread",
                        f"the {sec.platform} m platform plus one {sec.tread} m tread does not fit {where}")
        if "gaps" in fam:
            require(c(self.gaps.platform / 2) + c(self.gaps.width[1]) <= fh, "gaps.width",
                    f"the {self.gaps.platform} m platform plus a {self.gaps.width[1]} m gap does not fit {where}")
        for name in ("boxes", "obstacles"):
            if name in fam:
                sec = getattr(self, name)
                require(c(sec.platform / 2) + c(sec.size[1]) <= fh, f"{name}.size",
                        f"the {sec.platform} m platform plus a {sec.size[1]} m box does not fit {where}")

    def _check_resolution(self) -> None:
        fam = {FAMILY[t] for t in self.types_used}
        features: list[tuple[str, float]] = []
        if "stairs" in fam:
            features.append(("stairs.tread", self.stairs.tread))
        if "platforms" in fam:
            features.append(("platforms.tread", self.platforms.tread))
        if "gaps" in fam:
            features += [("gaps.width", self.gaps.width[0]), ("gaps.landing", self.gaps.landing)]
        if "boxes" in fam:
            features += [("boxes.size", self.boxes.size[0]), ("boxes.clearance", self.boxes.clearance)]
        if "obstacles" in fam:
            features += [("obstacles.size", self.obstacles.size[0]), ("obstacles.clearance", self.obstacles.clearance)]
        if "rough" in fam:
            # half a wavelength is one bump
            features.append(("rough.wavelength", self.rough.finest_wavelength / 2))
        if not features:
            return
        name, size = min(features, key=lambda f: f[1])
        cells = size / self.resolution
        require(cells >= MIN_FEATURE_CELLS - 1e-6, "resolution",
                f"{self.resolution} m is too coarse for the smallest feature, {name} = {size} m "
                f"(needs <= {size / MIN_FEATURE_CELLS:g} m, {MIN_FEATURE_CELLS} cells per feature)")


__all__ = [
    "TERRAIN_TYPES", "DISPLAY_NAMES", "FAMILY", "ASCENDING", "G1_FOOT_LENGTH", "TerrainGenConfig",
    "StairsConfig", "PlatformsConfig", "SlopeConfig", "RoughConfig", "GapsConfig", "BoxesConfig",
    "ObstaclesConfig",
]
