"""The code a stage runs: its package plus the repo-local modules it imports.

A stage's code is every file of the package that holds its entry module
(``stages/train/**``) and, transitively, every repo-local module those files
import (``shared/g1/...``, ``shared/amp_state.py``). Changing any of them makes
the stage stale; changing an unrelated shared module does not.
"""

from __future__ import annotations

import ast
import functools
import json
import os
from pathlib import Path

import blake3

_CACHE_FILE = ".pipeline/imports.json"
# Per repo: file -> [size, mtime_ns, imported repo modules]. Parsing every stage's files is what a
# no-op status spends most of its time on (8 train instances share one package), so the import
# graph is kept across runs, keyed like the hash cache on the file's size and mtime.
_caches: dict[Path, dict[str, list]] = {}
_dirty: set[Path] = set()


def _cache(root: Path) -> dict[str, list]:
    if root not in _caches:
        try:
            _caches[root] = json.loads((root / _CACHE_FILE).read_text())
        except (OSError, ValueError):
            _caches[root] = {}
    return _caches[root]


def save(root: Path) -> None:
    """Write the import-graph cache of ``root`` if it changed (atomically)."""
    root = root.resolve()
    if root not in _dirty:
        return
    path = root / _CACHE_FILE
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    tmp.write_text(json.dumps(_caches[root]))
    os.replace(tmp, path)
    _dirty.discard(root)

_PACKAGE_SUFFIXES = (".py", ".yaml", ".yml", ".json", ".txt")


@functools.cache
def _module_file(root: Path, module: str) -> Path | None:
    base = root.joinpath(*module.split("."))
    if (base / "__init__.py").is_file():
        return base / "__init__.py"
    if base.with_suffix(".py").is_file():
        return base.with_suffix(".py")
    return None


def _module_name(root: Path, path: Path) -> str:
    rel = path.relative_to(root).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _imports(root: Path, path: Path) -> set[str]:
    """Repo-local module names imported by ``path``, cached on its size and mtime."""
    st = path.stat()
    key = path.relative_to(root).as_posix()
    cache = _cache(root)
    hit = cache.get(key)
    if hit is not None and hit[0] == st.st_size and hit[1] == st.st_mtime_ns:
        return set(hit[2])
    found = _parse_imports(root, path)
    cache[key] = [st.st_size, st.st_mtime_ns, sorted(found)]
    _dirty.add(root)
    return found


def _parse_imports(root: Path, path: Path) -> set[str]:
    """Repo-local module names imported by ``path`` (absolute and relative imports)."""
    try:
        tree = ast.parse(path.read_text(), filename=str(path))
    except SyntaxError:
        return set()
    this = _module_name(root, path)
    pkg = this if path.name == "__init__.py" else this.rpartition(".")[0]
    found: set[str] = set()
    for node in ast.walk(tree):
        names: list[str] = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base_parts = pkg.split(".") if pkg else []
                base_parts = base_parts[: len(base_parts) - (node.level - 1)] if node.level > 1 else base_parts
                base = ".".join(p for p in base_parts if p)
                mod = f"{base}.{node.module}" if node.module else base
            else:
                mod = node.module or ""
            names = [mod] + [f"{mod}.{a.name}" for a in node.names]
        for name in names:
            parts = name.split(".")
            for i in range(1, len(parts) + 1):  # the module and each parent package's __init__
                if _module_file(root, ".".join(parts[:i])) is not None:
                    found.add(".".join(parts[:i]))
    return found


def code_files(root: Path, entry_module: str) -> list[Path]:
    """Sorted repo-relative files making up a stage's code."""
    return list(_code_files(root.resolve(), entry_module))


@functools.lru_cache(maxsize=64)
def _code_files(root: Path, entry_module: str) -> tuple[Path, ...]:
    """code_files, once per process (the 8 train instances share one package; code does not change
    while the engine runs)."""
    pkg_name = entry_module.rpartition(".")[0] or entry_module
    pkg_file = _module_file(root, pkg_name)
    files: set[Path] = set()
    todo: list[Path] = []
    if pkg_file is not None and pkg_file.name == "__init__.py":
        for p in pkg_file.parent.rglob("*"):
            if p.is_file() and p.suffix in _PACKAGE_SUFFIXES and "__pycache__" not in p.parts:
                files.add(p)
                if p.suffix == ".py":
                    todo.append(p)
    entry_file = _module_file(root, entry_module)
    if entry_file is not None and entry_file not in files:
        files.add(entry_file)
        todo.append(entry_file)
    seen = set(todo)
    while todo:
        f = todo.pop()
        for mod in _imports(root, f):
            mf = _module_file(root, mod)
            if mf is not None and mf not in seen:
                seen.add(mf)
                files.add(mf)
                todo.append(mf)
    return tuple(sorted(p.relative_to(root) for p in files))


def code_hashes(root: Path, entry_module: str) -> dict[str, str]:
    """repo-relative path -> blake3 of each code file."""
    return {p.as_posix(): blake3.blake3((root / p).read_bytes()).hexdigest() for p in code_files(root, entry_module)}


def combined(hashes: dict[str, str]) -> str:
    """One digest over a {path: hash} map."""
    h = blake3.blake3()
    for k in sorted(hashes):
        h.update(f"{k}\0{hashes[k]}\n".encode())
    return h.hexdigest()
