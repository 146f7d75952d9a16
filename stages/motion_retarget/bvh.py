"""A small, strict BVH reader.

Why not a PyPI reader: the maintained candidates (bvhio and friends) are not among
this project's pinned dependencies, and the lightweight ones (``bvh``) only tokenise
the file: they neither compute global joint positions nor report *where* a file is
broken. The retargeter needs both (errors must name the file and line), and the
format is small, so it is read here: any channel order and rotation order, per-joint
position channels, End Sites, the frame time, and global forward kinematics.

Conventions: rotation channels compose in the order they are listed, as intrinsic
rotations (R = R_c1 R_c2 R_c3, angles in degrees), which is what BVH writers
(MotionBuilder, Blender, CMU/LAFAN1 exports) mean. Position channels give a
joint's translation in its parent frame and replace the OFFSET on those axes
(the root's position channels are its absolute position). Units and up axis are
left as in the file; ``skeletons.keypoints_from_bvh`` converts them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

CHANNEL_NAMES = ("Xposition", "Yposition", "Zposition", "Xrotation", "Yrotation", "Zrotation")
"""The six BVH channel kinds (matched case-insensitively)."""
END_SITE_SUFFIX = "_End"
"""An End Site below joint ``J`` is named ``J_End``."""


class BvhError(ValueError):
    """A BVH file is malformed; the message starts with ``file:line:``."""


@dataclass
class BvhClip:
    """A parsed BVH: skeleton, raw channels and global joint transforms (file units and axes)."""

    path: Path
    """The file it came from."""
    names: tuple[str, ...]
    """Joint names in file order, End Sites included (``<parent>_End``)."""
    parents: tuple[int, ...]
    """Parent index per joint (-1 for the root)."""
    offsets: np.ndarray
    """[J, 3] OFFSET of each joint in its parent's frame (file units)."""
    channels: tuple[tuple[str, ...], ...]
    """Channel names per joint, as written (empty for End Sites)."""
    frame_time: float
    """Seconds per frame."""
    motion: np.ndarray
    """[T, C] raw channel values, C = total channel count."""
    positions: np.ndarray
    """[T, J, 3] global joint positions (file units, file axes)."""
    rotations: np.ndarray
    """[T, J, 3, 3] global joint orientations (End Sites take their parent's)."""

    @property
    def fps(self) -> float:
        """Frames per second."""
        return 1.0 / self.frame_time

    @property
    def num_frames(self) -> int:
        """T."""
        return int(self.motion.shape[0])

    def index(self, name: str) -> int:
        """Index of a joint by name (KeyError naming the file if absent)."""
        try:
            return self.names.index(name)
        except ValueError:
            raise KeyError(f"{self.path}: no joint named {name!r}") from None

    def chain_length(self, a: str, b: str) -> float:
        """Sum of OFFSET lengths on the tree path between joints ``a`` and ``b`` (file units)."""
        def up(i: int) -> list[int]:
            out = [i]
            while self.parents[out[-1]] >= 0:
                out.append(self.parents[out[-1]])
            return out
        pa, pb = up(self.index(a)), up(self.index(b))
        common = next(i for i in pa if i in pb)
        path = pa[:pa.index(common)] + pb[:pb.index(common)]
        return float(sum(np.linalg.norm(self.offsets[i]) for i in path))


class _Tokens:
    """Whitespace tokens of the hierarchy section, each with its 1-based line number."""

    def __init__(self, path: Path, lines: list[str]):
        self.path = path
        self.items: list[tuple[str, int]] = []
        self.pos = 0
        self.lines = lines

    def error(self, line: int, msg: str) -> BvhError:
        return BvhError(f"{self.path}:{line}: {msg}")

    def next(self, what: str) -> tuple[str, int]:
        if self.pos >= len(self.items):
            last = self.items[-1][1] if self.items else 1
            raise self.error(last, f"unexpected end of file while reading {what} (truncated file?)")
        tok = self.items[self.pos]
        self.pos += 1
        return tok

    def expect(self, word: str, what: str) -> int:
        tok, line = self.next(what)
        if tok.upper() != word.upper():
            raise self.error(line, f"expected {word!r} {what}, got {tok!r}")
        return line

    def number(self, what: str) -> float:
        tok, line = self.next(what)
        try:
            v = float(tok)
        except ValueError:
            raise self.error(line, f"expected a number for {what}, got {tok!r}") from None
        if not math.isfinite(v):
            raise self.error(line, f"non-finite value {tok!r} for {what}")
        return v


def _rot(axis: str, deg: np.ndarray) -> np.ndarray:
    """[T, 3, 3] rotation about one axis by ``deg`` degrees."""
    a = np.radians(deg)
    c, s = np.cos(a), np.sin(a)
    one, zero = np.ones_like(a), np.zeros_like(a)
    if axis == "X":
        m = [[one, zero, zero], [zero, c, -s], [zero, s, c]]
    elif axis == "Y":
        m = [[c, zero, s], [zero, one, zero], [-s, zero, c]]
    else:
        m = [[c, -s, zero], [s, c, zero], [zero, zero, one]]
    return np.moveaxis(np.array(m), (0, 1), (-2, -1))


def parse_bvh(path: str | Path) -> BvhClip:
    """Read a BVH file; raises ``BvhError`` naming the file and line on any defect."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8", errors="strict")
    except UnicodeDecodeError as exc:
        raise BvhError(f"{path}:1: not a text file ({exc.reason})") from None
    lines = text.splitlines()
    # The MOTION keyword splits the file: tokens before it, one frame per line after it.
    motion_line = next((i for i, ln in enumerate(lines) if ln.strip().upper() == "MOTION"), None)
    toks = _Tokens(path, lines)
    for i, ln in enumerate(lines[: motion_line if motion_line is not None else len(lines)]):
        for t in ln.split():
            toks.items.append((t, i + 1))

    names: list[str] = []
    parents: list[int] = []
    offsets: list[list[float]] = []
    channels: list[tuple[str, ...]] = []

    line = toks.expect("HIERARCHY", "at the start of the file")
    tok, line = toks.next("ROOT")
    if tok.upper() != "ROOT":
        raise toks.error(line, f"expected 'ROOT', got {tok!r}")

    def read_joint(parent: int, is_end: bool) -> None:
        if is_end:
            name = f"{names[parent]}{END_SITE_SUFFIX}"
        else:
            name, line = toks.next("a joint name")
            if name in ("{", "}"):
                raise toks.error(line, f"expected a joint name, got {name!r}")
            if name in names:
                raise toks.error(line, f"duplicate joint name {name!r}")
        idx = len(names)
        names.append(name)
        parents.append(parent)
        toks.expect("{", f"after joint {name!r}")
        toks.expect("OFFSET", f"in joint {name!r}")
        offsets.append([toks.number(f"OFFSET of {name!r}") for _ in range(3)])
        chans: tuple[str, ...] = ()
        if not is_end:
            tok, cline = toks.next(f"CHANNELS of {name!r}")
            if tok.upper() != "CHANNELS":
                raise toks.error(cline, f"expected 'CHANNELS' in joint {name!r}, got {tok!r}")
            n_tok, nline = toks.next(f"channel count of {name!r}")
            if not n_tok.isdigit() or not 0 <= int(n_tok) <= 6:
                raise toks.error(nline, f"joint {name!r}: channel count must be 0..6, got {n_tok!r}")
            got = []
            for _ in range(int(n_tok)):
                c, cl = toks.next(f"channels of {name!r}")
                match = next((k for k in CHANNEL_NAMES if k.lower() == c.lower()), None)
                if match is None:
                    raise toks.error(cl, f"joint {name!r}: unknown channel {c!r} (expected {', '.join(CHANNEL_NAMES)})")
                if match in got:
                    raise toks.error(cl, f"joint {name!r}: channel {match} listed twice")
                got.append(match)
            chans = tuple(got)
        channels.append(chans)
        while True:
            tok, tline = toks.next(f"the body of joint {name!r}")
            up = tok.upper()
            if up == "}":
                return
            if is_end:
                raise toks.error(tline, f"End Site of {names[parent]!r}: expected '}}', got {tok!r}")
            if up == "JOINT":
                read_joint(idx, False)
            elif up == "END":
                site, sline = toks.next("'Site'")
                if site.upper() != "SITE":
                    raise toks.error(sline, f"expected 'Site' after 'End', got {site!r}")
                read_joint(idx, True)
            else:
                raise toks.error(tline, f"joint {name!r}: expected JOINT, End Site or '}}', got {tok!r}")

    read_joint(-1, False)
    if toks.pos != len(toks.items):
        tok, line = toks.items[toks.pos]
        raise toks.error(line, f"unexpected {tok!r} after the root joint closed (only one ROOT is supported)")
    if motion_line is None:
        raise BvhError(f"{path}:{len(lines)}: no MOTION section (truncated file?)")

    # MOTION header: "Frames: N" then "Frame Time: dt", one per line.
    def header(i: int, label: str) -> tuple[str, int]:
        while i < len(lines) and not lines[i].strip():
            i += 1
        if i >= len(lines):
            raise BvhError(f"{path}:{len(lines)}: unexpected end of file, expected '{label}' (truncated file?)")
        ln = lines[i].strip()
        if not ln.lower().startswith(label.lower()):
            raise BvhError(f"{path}:{i + 1}: expected '{label} ...', got {ln[:40]!r}")
        return ln[len(label):].strip(), i

    val, i = header(motion_line + 1, "Frames:")
    if not val.isdigit():
        raise BvhError(f"{path}:{i + 1}: 'Frames:' must be a whole number, got {val!r}")
    n_frames = int(val)
    if n_frames == 0:
        raise BvhError(f"{path}:{i + 1}: zero-length clip (Frames: 0)")
    val, i = header(i + 1, "Frame Time:")
    try:
        frame_time = float(val)
    except ValueError:
        raise BvhError(f"{path}:{i + 1}: 'Frame Time:' must be a number, got {val!r}") from None
    if not (math.isfinite(frame_time) and frame_time > 0):
        raise BvhError(f"{path}:{i + 1}: 'Frame Time:' must be > 0, got {val!r}")

    n_chan = sum(len(c) for c in channels)
    chan_owner = [(names[j], c) for j, cs in enumerate(channels) for c in cs]
    rows: list[list[str]] = []
    row_lines: list[int] = []
    for k in range(i + 1, len(lines)):
        parts = lines[k].split()
        if not parts:
            continue
        if len(rows) == n_frames:
            raise BvhError(f"{path}:{k + 1}: more frame lines than 'Frames: {n_frames}'")
        if len(parts) != n_chan:
            raise BvhError(f"{path}:{k + 1}: frame {len(rows)} has {len(parts)} values, expected {n_chan} "
                           f"(one per channel)")
        rows.append(parts)
        row_lines.append(k + 1)
    if len(rows) < n_frames:
        raise BvhError(f"{path}:{len(lines)}: file ends after {len(rows)} of {n_frames} frames (truncated file?)")
    try:
        motion = np.array(rows, dtype=np.float64).reshape(n_frames, n_chan)
    except ValueError:
        for r, ln in zip(rows, row_lines, strict=True):
            for c, v in enumerate(r):
                try:
                    float(v)
                except ValueError:
                    jn, ch = chan_owner[c]
                    raise BvhError(f"{path}:{ln}: value {v!r} for {ch} of joint {jn!r} is not a number") from None
        raise
    bad = ~np.isfinite(motion)
    if bad.any():
        f, c = np.argwhere(bad)[0]
        jn, ch = chan_owner[c]
        raise BvhError(f"{path}:{row_lines[f]}: frame {f}: non-finite value {motion[f, c]} for {ch} "
                       f"of joint {jn!r}")

    offs = np.array(offsets, dtype=np.float64)
    positions, rotations = _forward_kinematics(parents, offs, channels, motion)
    return BvhClip(path=path, names=tuple(names), parents=tuple(parents), offsets=offs,
                   channels=tuple(channels), frame_time=frame_time, motion=motion,
                   positions=positions, rotations=rotations)


def _forward_kinematics(parents: list[int], offsets: np.ndarray, channels: list[tuple[str, ...]],
                        motion: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Global positions [T, J, 3] and orientations [T, J, 3, 3] from the raw channels."""
    T, J = motion.shape[0], len(parents)
    pos = np.zeros((T, J, 3))
    rot = np.zeros((T, J, 3, 3))
    col = 0
    for j in range(J):
        local_t = np.broadcast_to(offsets[j], (T, 3)).copy()
        local_r = np.broadcast_to(np.eye(3), (T, 3, 3)).copy()
        for c in channels[j]:
            v = motion[:, col]
            col += 1
            axis = c[0].upper()
            if c.endswith("position"):
                local_t[:, "XYZ".index(axis)] = v
            else:
                local_r = local_r @ _rot(axis, v)
        p = parents[j]
        if p < 0:
            rot[:, j] = local_r
            pos[:, j] = local_t
        else:
            rot[:, j] = rot[:, p] @ local_r
            pos[:, j] = pos[:, p] + np.einsum("tij,tj->ti", rot[:, p], local_t)
    return pos, rot
