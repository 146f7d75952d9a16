"""``manifest.json``: the SHA-256 of every file of a bundle, written last and verified before use."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

MANIFEST = "manifest.json"


class BundleError(RuntimeError):
    """The bundle is incomplete, tampered with or inconsistent; the message names the file or field."""


def sha256(path: Path) -> str:
    """Hex SHA-256 of a file."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _files(root: Path) -> list[str]:
    return sorted(p.relative_to(root).as_posix() for p in root.rglob("*") if p.is_file() and p.name != MANIFEST)


def write_manifest(root: Path) -> dict[str, str]:
    """Hash every file under ``root`` (except the manifest) into ``root/manifest.json``; the mapping."""
    files = {rel: sha256(root / rel) for rel in _files(root)}
    (root / MANIFEST).write_text(json.dumps({"algorithm": "sha256", "files": files}, indent=1) + "\n")
    return files


def verify_manifest(root: Path) -> dict[str, str]:
    """Raise BundleError naming the file unless every listed file matches and no file is unlisted."""
    root = Path(root)
    path = root / MANIFEST
    if not path.is_file():
        raise BundleError(f"{path}: missing; refusing an unverifiable bundle")
    try:
        doc = json.loads(path.read_text())
        files = doc["files"]
        if doc.get("algorithm") != "sha256" or not isinstance(files, dict):
            raise ValueError("expected algorithm sha256 and a files mapping")
    except (ValueError, KeyError, TypeError) as exc:
        raise BundleError(f"{path}: unreadable ({exc})") from None
    for rel, digest in files.items():
        p = root / rel
        if not p.is_file():
            raise BundleError(f"{p}: listed in {MANIFEST} but missing (incomplete bundle)")
        if sha256(p) != digest:
            raise BundleError(f"{p}: SHA-256 does not match {MANIFEST} (tampered or corrupted)")
    extra = sorted(set(_files(root)) - set(files))
    if extra:
        raise BundleError(f"{root}: file(s) not in {MANIFEST}: {extra}")
    return files
