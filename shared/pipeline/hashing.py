"""Content hashes of files and folders (blake3), with a stat-keyed cache.

The cache maps a path to ``(size, mtime_ns, inode, hash)``; a file whose stat
matches is not reread, so a no-op ``pipeline status`` over gigabytes costs one
``stat`` per file. ``verify`` bypasses the cache.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

import blake3

LOG_NAME = "log.txt"
"""Stage logs live beside outputs but are never part of a hash."""

_CHUNK = 1 << 22
_MT_THRESHOLD = 1 << 24  # files above 16 MiB are hashed on all cores


def hash_file(path: Path) -> str:
    """blake3 hex digest of a file's bytes."""
    size = path.stat().st_size
    h = blake3.blake3(max_threads=blake3.blake3.AUTO if size >= _MT_THRESHOLD else 1)
    if size >= _MT_THRESHOLD:
        h.update_mmap(path)
    else:
        with open(path, "rb") as f:
            while chunk := f.read(_CHUNK):
                h.update(chunk)
    return h.hexdigest()


@dataclass
class Entry:
    """The hash of one declared path (a file, or a folder's combined hash)."""

    hash: str
    """blake3 hex digest (for a folder: over its sorted (relpath, file hash) list)."""
    size: int
    """Bytes (for a folder: the sum over its files)."""
    files: dict[str, list] | None = None
    """For a folder: relpath -> [hash, size] of each file."""

    def to_json(self) -> dict:
        """Lock-file form."""
        d: dict = {"hash": self.hash, "size": self.size}
        if self.files is not None:
            d["nfiles"] = len(self.files)
            d["files"] = self.files
        return d


class HashCache:
    """Stat-keyed memo of file hashes, persisted as JSON under ``.pipeline/``."""

    def __init__(self, path: Path | None):
        self.path = path
        """Where the cache is stored (None: in memory only)."""
        self._data: dict[str, list] = {}
        self._dirty = False
        if path is not None and path.is_file():
            try:
                self._data = json.loads(path.read_text())
            except (OSError, ValueError):  # a corrupt cache is only a slow cache
                self._data = {}

    def file(self, path: Path, st: os.stat_result | None = None, use_cache: bool = True) -> tuple[str, int]:
        """(hash, size) of a file, from the cache when its stat is unchanged."""
        st = st or path.stat()
        key = str(path)
        if use_cache:
            hit = self._data.get(key)
            if hit is not None and hit[0] == st.st_size and hit[1] == st.st_mtime_ns and hit[2] == st.st_ino:
                return hit[3], st.st_size
        digest = hash_file(path)
        self._data[key] = [st.st_size, st.st_mtime_ns, st.st_ino, digest]
        self._dirty = True
        return digest, st.st_size

    def entry(self, path: Path, use_cache: bool = True) -> Entry | None:
        """Hash of a file or folder; None when it does not exist."""
        if path.is_file():
            digest, size = self.file(path, use_cache=use_cache)
            return Entry(digest, size)
        if not path.is_dir():
            return None
        files: dict[str, list] = {}
        total = 0
        for dirpath, dirnames, filenames in os.walk(path):
            dirnames.sort()
            for fn in filenames:
                if fn == LOG_NAME and dirpath == str(path):
                    continue
                fp = Path(dirpath) / fn
                digest, size = self.file(fp, fp.stat(), use_cache=use_cache)
                files[fp.relative_to(path).as_posix()] = [digest, size]
                total += size
        h = blake3.blake3()
        for rel in sorted(files):
            h.update(f"{rel}\0{files[rel][0]}\n".encode())
        return Entry(h.hexdigest(), total, dict(sorted(files.items())))

    def save(self) -> None:
        """Persist new entries (atomically), dropping entries of files that no longer exist."""
        if not self._dirty or self.path is None:
            return
        self.path.parent.mkdir(parents=True, exist_ok=True)
        live = {k: v for k, v in self._data.items() if os.path.exists(k)}
        tmp = self.path.with_suffix(f".tmp{os.getpid()}")
        tmp.write_text(json.dumps(live, separators=(",", ":")))
        os.replace(tmp, self.path)
        self._dirty = False
