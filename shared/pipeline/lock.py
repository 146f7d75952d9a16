"""``pipeline.lock``: what each stage last ran with and produced (JSON, indented).

Per stage: the profile, the resolved params (and the raw layers they came
from), the hash of each dep, the hash of each optional dep or ``{"absent": true}``
(only for a stage that declares some), the hash of each code file, the hash and
size of each output (per file for folders), the duration and the key package versions.
"""

from __future__ import annotations

import json
import os
from importlib import metadata
from pathlib import Path
from typing import Any

LOCK_NAME = "pipeline.lock"
KEY_PACKAGES = ("numpy", "torch", "mujoco", "pin", "rsl-rl-lib", "pyarrow", "onnx", "onnxruntime", "trimesh")
"""Packages whose version change makes every stage stale."""

_VERSIONS: dict[str, str] | None = None


def package_versions() -> dict[str, str]:
    """Installed versions of ``KEY_PACKAGES`` ("missing" when absent)."""
    global _VERSIONS
    if _VERSIONS is None:
        out = {}
        for name in KEY_PACKAGES:
            try:
                out[name] = metadata.version(name)
            except metadata.PackageNotFoundError:
                out[name] = "missing"
        _VERSIONS = out
    return dict(_VERSIONS)


def read(root: Path) -> dict[str, Any]:
    """The lock's ``stages`` mapping ({} when there is no lock yet)."""
    path = root / LOCK_NAME
    if not path.is_file():
        return {}
    try:
        data = json.loads(path.read_text())
    except ValueError as exc:
        raise ValueError(f"{path}: corrupt lock file ({exc}); delete it to rebuild from scratch") from None
    return dict(data.get("stages", {}))


def write_stage(root: Path, name: str, record: dict[str, Any]) -> None:
    """Replace one stage's record, atomically (write a temp file, then rename)."""
    stages = read(root)
    stages[name] = record
    path = root / LOCK_NAME
    tmp = path.with_name(f".{LOCK_NAME}.tmp{os.getpid()}")
    tmp.write_text(json.dumps({"version": 1, "stages": stages}, indent=1, sort_keys=False) + "\n")
    os.replace(tmp, path)
