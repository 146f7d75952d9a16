"""shared.config: typed dataclass configs built from mappings."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import pytest

from shared.config import ConfigError, build, deep_merge, flatten, require, to_dict


@dataclass
class Inner:
    lr: float = 1e-3
    layers: tuple[int, ...] = (256, 128)


@dataclass
class Outer:
    name: str = "x"
    steps: int = 10
    mode: Literal["a", "b"] = "a"
    inner: Inner = field(default_factory=Inner)
    weights: dict[str, float] = field(default_factory=dict)
    seed: int | None = None

    def __post_init__(self) -> None:
        require(self.steps > 0, "steps", f"must be > 0, got {self.steps}")


def test_build_nested_and_coerce() -> None:
    cfg = build(Outer, {"steps": 3, "inner": {"lr": 1, "layers": [64]}, "weights": {"alive": 2}})
    assert cfg.steps == 3 and cfg.inner.lr == 1.0 and isinstance(cfg.inner.lr, float)
    assert cfg.inner.layers == (64,) and cfg.weights == {"alive": 2.0}
    assert to_dict(cfg)["inner"] == {"lr": 1.0, "layers": [64]}


@pytest.mark.parametrize("data,message", [
    ({"stpes": 3}, "train.stpes: unknown key for Outer"),
    ({"steps": "3"}, "train.steps: expected int, got '3'"),
    ({"steps": True}, "train.steps: expected int, got True"),
    ({"mode": "c"}, "train.mode: expected one of ['a', 'b'], got 'c'"),
    ({"inner": {"lr": "fast"}}, "train.inner.lr: expected float, got 'fast'"),
    ({"inner": {"layers": [1, "x"]}}, "train.inner.layers[1]: expected int"),
    ({"inner": {"depth": 2}}, "train.inner.depth: unknown key for Inner"),
    ({"steps": 0}, "train.steps: must be > 0, got 0"),
])
def test_errors_name_the_key(data: dict, message: str) -> None:
    with pytest.raises(ConfigError) as exc:
        build(Outer, data, "train")
    assert message in str(exc.value)


def test_merge_and_flatten() -> None:
    merged = deep_merge({"inner": {"lr": 1.0, "layers": [1]}}, {"inner.lr": 2.0, "steps": 4})
    assert merged == {"inner": {"lr": 2.0, "layers": [1]}, "steps": 4}
    assert flatten(merged) == {"inner.lr": 2.0, "inner.layers": [1], "steps": 4}
