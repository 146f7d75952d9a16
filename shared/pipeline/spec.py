"""``pipeline.yaml``: load, validate and resolve the declared stages and profiles.

Schema::

    default_profile: cpu
    stages:
      <name>:
        entry: package.module:function    # run(cfg: <ConfigDataclass>, ctx: StageContext)
        params: {key: value, ...}         # overrides of the config dataclass defaults
        deps: [path, ...]                 # files, or other stages' outs (that makes the DAG edges)
        outs: [artifacts/<name>/..., ...] # files or folders under artifacts/<name>/
    profiles:
      <profile>:
        <stage>: {key: value, ...}        # dotted keys allowed: {ppo.learning_rate: 3.0e-4}

Params resolve as: dataclass defaults <- stage params <- profile <- ``-s stage.key=value``.
Every error is a ``SpecError`` naming ``pipeline.yaml:<line>`` and the key; the CLI exits 2.
"""

from __future__ import annotations

import dataclasses
import importlib
import inspect
import sys
import typing
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath
from typing import Any

import yaml

from shared.config import ConfigError, build, deep_merge, to_dict

PROFILES_REQUIRED = ("smoke", "cpu", "paper")
"""Profiles every pipeline.yaml of this project declares (fixtures may declare fewer)."""


class SpecError(Exception):
    """pipeline.yaml (or a CLI argument about it) is invalid; the message names the key or line."""

    exit_code = 2


# --------------------------------------------------------------------------- YAML with line numbers


def _load_yaml_with_lines(text: str, filename: str) -> tuple[Any, dict[tuple[str, ...], int]]:
    """Parse YAML, returning the data and a map from key path to its 1-based line."""
    try:
        root = yaml.compose(text, Loader=yaml.SafeLoader)
    except yaml.YAMLError as exc:
        raise SpecError(f"{filename}: invalid YAML: {exc}") from None
    lines: dict[tuple[str, ...], int] = {}
    constructor = yaml.SafeLoader(text)

    def walk(node: yaml.Node, path: tuple[str, ...]) -> Any:
        lines.setdefault(path, node.start_mark.line + 1)
        if isinstance(node, yaml.MappingNode):
            out = {}
            for k_node, v_node in node.value:
                key = str(constructor.construct_object(k_node, deep=True))
                if key in out:
                    raise SpecError(f"{filename}:{k_node.start_mark.line + 1}: duplicate key {key!r}")
                lines[path + (key,)] = k_node.start_mark.line + 1
                out[key] = walk(v_node, path + (key,))
            return out
        if isinstance(node, yaml.SequenceNode):
            return [walk(v, path + (str(i),)) for i, v in enumerate(node.value)]
        return constructor.construct_object(node, deep=True)

    return (walk(root, ()) if root is not None else {}), lines


# --------------------------------------------------------------------------- model


@dataclass
class Stage:
    """One declared stage."""

    name: str
    """Stage name (a key of ``stages:``)."""
    entry: str
    """``package.module:function``."""
    params: dict[str, Any]
    """Params as written in pipeline.yaml (before profile and -s overrides)."""
    deps: list[str]
    """Repo-relative dep paths."""
    outs: list[str]
    """Repo-relative output paths, each under artifacts/<name>/."""
    config_cls: type = object
    """The config dataclass read from the entry's first parameter annotation."""
    fn: Callable[..., Any] | None = None
    """The imported entry function."""
    upstream: list[str] = field(default_factory=list)
    """Stages whose outs this stage depends on."""

    @property
    def module(self) -> str:
        """The entry's module name."""
        return self.entry.split(":", 1)[0]


@dataclass
class PipelineSpec:
    """A validated pipeline.yaml."""

    root: Path
    """Repository root (the folder holding pipeline.yaml)."""
    path: Path
    """The pipeline.yaml file."""
    stages: dict[str, Stage]
    """Stages in topological order."""
    profiles: dict[str, dict[str, dict[str, Any]]]
    """profile -> stage -> param overrides."""
    default_profile: str
    """Profile used when --profile is not given."""
    lines: dict[tuple[str, ...], int] = field(default_factory=dict, repr=False)

    # ----------------------------------------------------------------- graph

    def downstream(self, names: list[str]) -> list[str]:
        """``names`` plus every stage depending on them, in topological order."""
        keep = set(names)
        for name, st in self.stages.items():
            if any(u in keep for u in st.upstream):
                keep.add(name)
        return [n for n in self.stages if n in keep]

    def upstream_closure(self, names: list[str]) -> list[str]:
        """``names`` plus everything they depend on, in topological order."""
        keep = set(names)
        for name in reversed(list(self.stages)):
            if name in keep:
                keep.update(self.stages[name].upstream)
        return [n for n in self.stages if n in keep]

    def producer_of(self, dep: str) -> str | None:
        """The stage whose out is ``dep`` or contains it, if any."""
        d = PurePosixPath(dep)
        for name, st in self.stages.items():
            for out in st.outs:
                o = PurePosixPath(out)
                if d == o or o in d.parents:
                    return name
        return None

    def check_stage_name(self, name: str, what: str) -> None:
        """Raise ``SpecError`` unless ``name`` is a declared stage."""
        if name not in self.stages:
            raise SpecError(f"{what}: unknown stage {name!r} (stages: {', '.join(self.stages)})")

    # ----------------------------------------------------------------- params

    def line(self, *path: str) -> str:
        """``pipeline.yaml:<line>`` of the deepest known prefix of ``path``."""
        for i in range(len(path), -1, -1):
            if path[:i] in self.lines:
                return f"{self.path.name}:{self.lines[path[:i]]}"
        return self.path.name

    def resolve_params(self, profile: str | None = None,
                       overrides: Mapping[str, Mapping[str, Any]] | None = None) -> dict[str, Any]:
        """Resolved config dataclass per stage for ``profile`` plus ``-s`` overrides."""
        profile = profile or self.default_profile
        if profile not in self.profiles:
            raise SpecError(f"--profile: unknown profile {profile!r} (profiles: {', '.join(self.profiles)})")
        overrides = overrides or {}
        for name in overrides:
            self.check_stage_name(name, "-s")
        out = {}
        for name, st in self.stages.items():
            layers = [
                (st.params, f"stages.{name}.params", ("stages", name, "params")),
                (self.profiles[profile].get(name, {}), f"profiles.{profile}.{name}", ("profiles", profile, name)),
                (overrides.get(name, {}), f"-s {name}", ()),
            ]
            merged: dict[str, Any] = {}
            for layer, where, lpath in layers:
                try:
                    build(st.config_cls, deep_merge({}, layer), where)
                except ConfigError as exc:
                    key = str(exc).split(":", 1)[0].removeprefix(where).strip(".")
                    loc = self.line(*lpath, *key.split(".")) + ": " if lpath else ""
                    raise SpecError(f"{loc}{exc}") from None
                merged = deep_merge(merged, layer)
            try:
                out[name] = build(st.config_cls, merged, name)
            except ConfigError as exc:
                raise SpecError(f"{self.path.name}: stage {name!r}: {exc}") from None
        return out


# --------------------------------------------------------------------------- loading


def find_root(start: Path | None = None) -> Path:
    """The nearest folder at or above ``start`` holding a pipeline.yaml."""
    here = (start or Path.cwd()).resolve()
    for d in (here, *here.parents):
        if (d / "pipeline.yaml").is_file():
            return d
    raise SpecError(f"no pipeline.yaml in {here} or any parent folder")


def _import_entry(entry: str, where: str, root: Path) -> tuple[Callable[..., Any], type]:
    if ":" not in entry:
        raise SpecError(f"{where}: entry {entry!r} must be 'package.module:function'")
    mod_name, fn_name = entry.split(":", 1)
    if str(root) not in sys.path:
        sys.path.insert(0, str(root))
    try:
        mod = importlib.import_module(mod_name)
    except Exception as exc:  # any import-time failure is a spec error, reported with its cause
        raise SpecError(f"{where}: entry {entry!r} does not import: {type(exc).__name__}: {exc}") from None
    fn = getattr(mod, fn_name, None)
    if not callable(fn):
        raise SpecError(f"{where}: entry {entry!r}: module {mod_name!r} has no function {fn_name!r}")
    params = list(inspect.signature(fn).parameters.values())
    try:
        hints = typing.get_type_hints(fn)
    except Exception as exc:
        raise SpecError(f"{where}: entry {entry!r}: cannot read its annotations: {exc}") from None
    cfg_cls = hints.get(params[0].name) if params else None
    if len(params) != 2 or not (isinstance(cfg_cls, type) and dataclasses.is_dataclass(cfg_cls)):
        raise SpecError(
            f"{where}: entry {entry!r} must have the signature run(cfg: <ConfigDataclass>, ctx: StageContext)"
        )
    return fn, cfg_cls


def _str_list(value: Any, where: str) -> list[str]:
    if value is None:
        return []
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        raise SpecError(f"{where}: expected a list of paths, got {value!r}")
    return value


def _norm_rel(p: str, where: str) -> str:
    pp = PurePosixPath(p)
    if pp.is_absolute() or ".." in pp.parts:
        raise SpecError(f"{where}: path {p!r} must be relative to the repo and stay inside it")
    return str(pp)


def load(path: Path | None = None, *, import_entries: bool = True) -> PipelineSpec:
    """Load and validate pipeline.yaml (found upward from the cwd when ``path`` is None)."""
    path = (path or find_root() / "pipeline.yaml").resolve()
    if not path.is_file():
        raise SpecError(f"{path}: no such file")
    root = path.parent
    data, lines = _load_yaml_with_lines(path.read_text(), path.name)

    def at(*p: str) -> str:
        for i in range(len(p), -1, -1):
            if p[:i] in lines:
                return f"{path.name}:{lines[p[:i]]}"
        return path.name

    if not isinstance(data, dict):
        raise SpecError(f"{path.name}: expected a mapping at the top level")
    unknown_top = set(data) - {"stages", "profiles", "default_profile"}
    if unknown_top:
        k = sorted(unknown_top)[0]
        raise SpecError(f"{at(k)}: unknown top-level key {k!r} (known: default_profile, profiles, stages)")
    raw_stages = data.get("stages") or {}
    if not isinstance(raw_stages, dict) or not raw_stages:
        raise SpecError(f"{at('stages')}: 'stages' must be a non-empty mapping")

    stages: dict[str, Stage] = {}
    for name, raw in raw_stages.items():
        where = f"{at('stages', name)}: stages.{name}"
        if not isinstance(raw, dict):
            raise SpecError(f"{where}: expected a mapping")
        bad = set(raw) - {"entry", "params", "deps", "outs"}
        if bad:
            k = sorted(bad)[0]
            raise SpecError(f"{at('stages', name, k)}: stages.{name}.{k}: unknown key (known: entry, params, deps, outs)")
        if "entry" not in raw or not isinstance(raw["entry"], str):
            raise SpecError(f"{where}.entry: missing (expected 'package.module:function')")
        params = raw.get("params") or {}
        if not isinstance(params, dict):
            raise SpecError(f"{at('stages', name, 'params')}: stages.{name}.params: expected a mapping")
        deps = [_norm_rel(d, f"{at('stages', name, 'deps', str(i))}: stages.{name}.deps[{i}]")
                for i, d in enumerate(_str_list(raw.get("deps"), f"{where}.deps"))]
        outs = []
        for i, o in enumerate(_str_list(raw.get("outs"), f"{where}.outs")):
            loc = f"{at('stages', name, 'outs', str(i))}: stages.{name}.outs[{i}]"
            o = _norm_rel(o, loc)
            parts = PurePosixPath(o).parts
            if len(parts) < 3 or parts[0] != "artifacts" or parts[1] != name:
                raise SpecError(f"{loc}: out {o!r} must lie under artifacts/{name}/")
            outs.append(o)
        if not outs:
            raise SpecError(f"{where}.outs: a stage must declare at least one out")
        stages[name] = Stage(name=name, entry=raw["entry"], params=params, deps=deps, outs=outs)

    spec = PipelineSpec(root=root, path=path, stages=stages, profiles={}, default_profile="cpu", lines=lines)

    # deps -> edges; a dep that no stage produces must exist on disk
    for name, st in stages.items():
        for i, d in enumerate(st.deps):
            prod = spec.producer_of(d)
            if prod == name:
                raise SpecError(f"{at('stages', name, 'deps', str(i))}: stages.{name}.deps[{i}]: {d!r} is the stage's own out")
            if prod is None:
                if not (root / d).exists():
                    raise SpecError(
                        f"{at('stages', name, 'deps', str(i))}: stages.{name}.deps[{i}]: unknown dep {d!r}: "
                        "no stage declares it as an out and no such file exists"
                    )
            elif prod not in st.upstream:
                st.upstream.append(prod)

    # topological order (Kahn), reporting a cycle by its members
    order: list[str] = []
    indeg = {n: len(s.upstream) for n, s in stages.items()}
    ready = [n for n in stages if indeg[n] == 0]
    while ready:
        n = ready.pop(0)
        order.append(n)
        for m, s in stages.items():
            if n in s.upstream:
                indeg[m] -= 1
                if indeg[m] == 0:
                    ready.append(m)
    if len(order) != len(stages):
        cyc = [n for n in stages if n not in order]
        raise SpecError(f"{at('stages', cyc[0])}: dependency cycle among stages: {' -> '.join(cyc + cyc[:1])}")
    spec.stages = {n: stages[n] for n in order}

    # profiles
    raw_profiles = data.get("profiles") or {}
    if not isinstance(raw_profiles, dict):
        raise SpecError(f"{at('profiles')}: 'profiles' must be a mapping")
    for pname, pdata in raw_profiles.items():
        pdata = pdata or {}
        if not isinstance(pdata, dict):
            raise SpecError(f"{at('profiles', pname)}: profiles.{pname}: expected a mapping of stage -> params")
        for sname, sparams in pdata.items():
            if sname not in stages:
                raise SpecError(f"{at('profiles', pname, sname)}: profiles.{pname}.{sname}: unknown stage {sname!r}")
            if not isinstance(sparams, dict):
                raise SpecError(f"{at('profiles', pname, sname)}: profiles.{pname}.{sname}: expected a mapping")
        spec.profiles[pname] = {k: dict(v or {}) for k, v in pdata.items()}
    spec.profiles.setdefault("cpu", {})
    spec.default_profile = str(data.get("default_profile", "cpu"))
    if spec.default_profile not in spec.profiles:
        raise SpecError(f"{at('default_profile')}: default_profile {spec.default_profile!r} is not a declared profile")

    if import_entries:
        for name, st in spec.stages.items():
            st.fn, st.config_cls = _import_entry(st.entry, f"{at('stages', name, 'entry')}: stages.{name}.entry", root)
        # validate every profile's params now, so a bad one fails before anything runs
        for pname in spec.profiles:
            spec.resolve_params(pname)
    return spec


def parse_overrides(items: tuple[str, ...] | list[str]) -> dict[str, dict[str, Any]]:
    """``["train.ppo.lr=3e-4"]`` -> ``{"train": {"ppo.lr": 0.0003}}`` (values parsed as YAML)."""
    out: dict[str, dict[str, Any]] = {}
    for item in items:
        if "=" not in item or "." not in item.split("=", 1)[0]:
            raise SpecError(f"-s {item!r}: expected stage.key=value")
        key, raw = item.split("=", 1)
        stage, param = key.split(".", 1)
        try:
            value = yaml.safe_load(raw) if raw != "" else ""
        except yaml.YAMLError:
            value = raw
        # YAML 1.1 reads 3e-4 as a string; accept plain floats written that way
        if isinstance(value, str):
            try:
                value = float(value) if any(c in value for c in ".eE") else value
            except ValueError:
                pass
        out.setdefault(stage, {})[param] = value
    return out


def params_dict(cfg: Any) -> dict[str, Any]:
    """Resolved config as a plain dict (what the lock records)."""
    return to_dict(cfg)
