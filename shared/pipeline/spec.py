"""``pipeline.yaml``: load, validate and resolve the declared stages and profiles.

Schema::

    default_profile: cpu
    default_targets: [stage, ...]         # what a plain `pipeline run` builds (with its upstream); default: all
    stages:
      <name>:
        entry: package.module:function    # run(cfg: <ConfigDataclass>, ctx: StageContext)
        params: {key: value, ...}         # overrides of the config dataclass defaults
        matrix:                           # optional: one instance <name>@<key> per entry (DVC's matrix)
          <key>: {key: value, ...}        #   its params over the stage's; outs under artifacts/<name>/<key>/
        deps: [path, ...]                 # files, or other stages' outs (that makes the DAG edges);
                                          #   artifacts/<matrix>/*/<out>: that out of every instance
        optional_deps: [path, ...]        # inputs used if present (same paths as deps, none also in deps):
                                          #   hashed when present, recorded absent when not; a run never
                                          #   builds their producer for them, but one it builds anyway runs
                                          #   first; the stage sees the present ones (ctx.optional)
        outs: [artifacts/<name>/..., ...] # files or folders under artifacts/<name>/
    profiles:
      <profile>:
        <stage>: {key: value, ...}        # dotted keys allowed: {ppo.learning_rate: 3.0e-4}
        <stage>@<key>: {key: value, ...}  # one matrix instance only

Params resolve as: dataclass defaults <- stage params <- profile <- ``-s stage.key=value``; for a
matrix instance: stage params <- profile's stage <- instance params <- profile's ``stage@key`` <- ``-s
stage.k=v`` <- ``-s stage@key.k=v``.
The config dataclass is found from the entry's annotation without importing the entry module
(its ``from X import Cls`` is followed), so loading the spec never imports torch.
Every error is a ``SpecError`` naming ``pipeline.yaml:<line>`` and the key; the CLI exits 2.
"""

from __future__ import annotations

import ast
import dataclasses
import importlib
import importlib.util
import inspect
import re
import sys
import typing
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath
from typing import Any

import yaml

from shared.config import ConfigError, build, deep_merge, to_dict

INSTANCE_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]*")
"""A matrix instance name: one path part (it names the folder artifacts/<stage>/<instance>/)."""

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
    """The config dataclass of the entry's first parameter (``object`` until ``config_cls`` imports it)."""
    upstream: list[str] = field(default_factory=list)
    """Stages whose outs this stage depends on."""
    optional_deps: list[str] = field(default_factory=list)
    """Repo-relative paths read if present (``optional_deps:``)."""
    after: list[str] = field(default_factory=list)
    """Producers of optional deps: ordering only (run first when the same run builds them), never pulled in."""
    base: str = ""
    """The declared stage name (the matrix name for an instance, else ``name``)."""
    instance: str | None = None
    """Matrix instance key (``mlp`` of ``train@mlp``), None for a plain stage."""
    instance_params: dict[str, Any] = field(default_factory=dict)
    """The instance's own params (over ``params``)."""

    @property
    def module(self) -> str:
        """The entry's module name."""
        return self.entry.split(":", 1)[0]

    @property
    def folder(self) -> str:
        """Repo-relative folder the stage publishes: artifacts/<name>/ or artifacts/<matrix>/<instance>/."""
        return f"artifacts/{self.base}/{self.instance}" if self.instance else f"artifacts/{self.name}"

    @property
    def yaml_path(self) -> tuple[str, ...]:
        """Key path of the stage's declaration in pipeline.yaml."""
        return ("stages", self.base)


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
    matrices: dict[str, list[str]] = field(default_factory=dict)
    """Matrix stage name -> its instance stage names (``train`` -> [``train@mlp``, ...])."""
    default_targets: list[str] = field(default_factory=list)
    """What a plain ``pipeline run`` builds, with its upstream (empty: every stage)."""

    # ----------------------------------------------------------------- graph

    def downstream(self, names: list[str]) -> list[str]:
        """``names`` plus every stage depending on them (optional deps included), in topological order."""
        keep = set(names)
        for name, st in self.stages.items():
            if any(u in keep for u in st.upstream + st.after):
                keep.add(name)
        return [n for n in self.stages if n in keep]

    def upstream_closure(self, names: list[str]) -> list[str]:
        """``names`` plus everything they depend on, in topological order (optional deps' producers are not
        followed: an optional input never pulls its producer into a run)."""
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
        """Raise ``SpecError`` unless ``name`` is a stage, a matrix instance or a matrix."""
        if name not in self.stages and name not in self.matrices:
            known = [n for n in self.stages if "@" not in n] + list(self.matrices)
            raise SpecError(f"{what}: unknown stage {name!r} (stages: {', '.join(known)}; "
                            f"instances: <matrix>@<key>)")

    def expand(self, names: list[str], what: str) -> list[str]:
        """Stage names with each matrix name replaced by all its instances (checked)."""
        out: list[str] = []
        for n in names:
            self.check_stage_name(n, what)
            out += self.matrices.get(n, [n] if n in self.stages else [])
        return out

    def config_cls(self, name: str) -> type:
        """The config dataclass of a stage (imported on first use; the entry module is not)."""
        st = self.stages[name]
        if st.config_cls is object:
            where = f"{self.line(*st.yaml_path, 'entry')}: stages.{st.base}.entry"
            cls = _config_class(st.entry, where, self.root)
            for other in self.stages.values():
                if other.entry == st.entry:
                    other.config_cls = cls
        return st.config_cls

    # ----------------------------------------------------------------- params

    def validate(self) -> None:
        """Import every config class and resolve every profile's params (raises ``SpecError``)."""
        for pname in self.profiles:
            self.resolve_params(pname)

    def line(self, *path: str) -> str:
        """``pipeline.yaml:<line>`` of the deepest known prefix of ``path``."""
        for i in range(len(path), -1, -1):
            if path[:i] in self.lines:
                return f"{self.path.name}:{self.lines[path[:i]]}"
        return self.path.name

    def resolve_params(self, profile: str | None = None,
                       overrides: Mapping[str, Mapping[str, Any]] | None = None,
                       names: list[str] | None = None) -> dict[str, Any]:
        """Resolved config dataclass per stage (``names``, default all) for ``profile`` plus ``-s`` overrides."""
        profile = profile or self.default_profile
        if profile not in self.profiles:
            raise SpecError(f"--profile: unknown profile {profile!r} (profiles: {', '.join(self.profiles)})")
        overrides = overrides or {}
        for name in overrides:
            self.check_stage_name(name, "-s")
        out = {}
        for name in names if names is not None else self.stages:
            st = self.stages[name]
            cls = self.config_cls(name)
            merged: dict[str, Any] = {}
            for layer, where, lpath in self.param_layers(name, profile, overrides):
                try:
                    build(cls, deep_merge({}, layer), where)
                except ConfigError as exc:
                    key = str(exc).split(":", 1)[0].removeprefix(where).strip(".")
                    loc = self.line(*lpath, *key.split(".")) + ": " if lpath else ""
                    raise SpecError(f"{loc}{exc}") from None
                merged = deep_merge(merged, layer)
            try:
                out[name] = build(cls, merged, name)
            except ConfigError as exc:
                raise SpecError(f"{self.line(*st.yaml_path)}: stage {name!r}: {exc}") from None
        return out

    def param_layers(self, name: str, profile: str, overrides: Mapping[str, Mapping[str, Any]]
                     ) -> list[tuple[dict[str, Any], str, tuple[str, ...]]]:
        """(params, where, yaml key path) layers of a stage, lowest priority first."""
        st = self.stages[name]
        b, prof = st.base, self.profiles.get(profile, {})
        layers = [(st.params, f"stages.{b}.params", ("stages", b, "params"))]
        if st.instance is not None:
            # the instance's own params are what tells it apart (no_mse's loss_coef 0): a profile's
            # stage-wide settings (iterations, envs) do not undo them; a profile's stage@key layer can
            layers.append((prof.get(b, {}), f"profiles.{profile}.{b}", ("profiles", profile, b)))
            layers.append((st.instance_params, f"stages.{b}.matrix.{st.instance}",
                           ("stages", b, "matrix", st.instance)))
        layers.append((prof.get(name, {}), f"profiles.{profile}.{name}", ("profiles", profile, name)))
        if st.instance is not None:
            layers.append((dict(overrides.get(b, {})), f"-s {b}", ()))
        layers.append((dict(overrides.get(name, {})), f"-s {name}", ()))
        return layers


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


def _module_path(root: Path, module: str) -> Path | None:
    base = root.joinpath(*module.split("."))
    for f in (base.with_suffix(".py"), base / "__init__.py"):
        if f.is_file():
            return f
    return None


def _config_class(entry: str, where: str, root: Path) -> type:
    """The entry's config dataclass, read from its source: the module that defines the class is imported,
    the entry module only when it defines the class itself (a light config module keeps torch out)."""
    if ":" not in entry:
        raise SpecError(f"{where}: entry {entry!r} must be 'package.module:function'")
    mod_name, fn_name = entry.split(":", 1)
    path = _module_path(root, mod_name)
    if path is None:
        return _import_entry(entry, where, root)[1]  # not a repo file (an installed module): import it
    try:
        tree = ast.parse(path.read_text(), filename=str(path))
    except SyntaxError as exc:
        raise SpecError(f"{where}: entry {entry!r} does not import: SyntaxError: {exc}") from None
    fn = next((n for n in tree.body if isinstance(n, ast.FunctionDef) and n.name == fn_name), None)
    if fn is None:
        return _import_entry(entry, where, root)[1]  # defined dynamically, or absent: let the import say
    args = fn.args.posonlyargs + fn.args.args
    ann = args[0].annotation if len(args) == 2 else None
    cls_name = ann.value if isinstance(ann, ast.Constant) and isinstance(ann.value, str) else \
        ann.id if isinstance(ann, ast.Name) else None
    source = None
    package = mod_name if path.name == "__init__.py" else mod_name.rpartition(".")[0]
    for node in tree.body:
        if isinstance(node, ast.ImportFrom) and any((a.asname or a.name) == cls_name for a in node.names):
            if node.level:  # from .config import X, relative to the entry's package
                base = package.split(".")[: len(package.split(".")) - (node.level - 1)]
                source = ".".join([*base, *([node.module] if node.module else [])])
            elif node.module:
                source = node.module
            cls_name = next(a.name for a in node.names if (a.asname or a.name) == cls_name)
    if cls_name is None or source is None:
        return _import_entry(entry, where, root)[1]
    if str(root) not in sys.path:
        sys.path.insert(0, str(root))
    try:
        cls = getattr(importlib.import_module(source), cls_name)
    except Exception as exc:
        raise SpecError(f"{where}: entry {entry!r}: its config {source}.{cls_name} does not import: "
                        f"{type(exc).__name__}: {exc}") from None
    if not (isinstance(cls, type) and dataclasses.is_dataclass(cls)):
        raise SpecError(f"{where}: entry {entry!r} must have the signature run(cfg: <ConfigDataclass>, ctx: StageContext)")
    return cls


def _check_entry_source(entry: str, where: str, root: Path) -> None:
    """The entry's module file exists and defines the function (read, not imported)."""
    if ":" not in entry:
        raise SpecError(f"{where}: entry {entry!r} must be 'package.module:function'")
    mod_name, fn_name = entry.split(":", 1)
    path = _module_path(root, mod_name)
    if path is None:
        if (root / mod_name.split(".")[0]).is_dir() or importlib.util.find_spec(mod_name.split(".")[0]) is None:
            raise SpecError(f"{where}: entry {entry!r} does not import: ModuleNotFoundError: no module {mod_name!r}")
        return
    try:
        tree = ast.parse(path.read_text(), filename=str(path))
    except SyntaxError as exc:
        raise SpecError(f"{where}: entry {entry!r} does not import: SyntaxError: {exc}") from None
    names = {n.name for n in tree.body if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef))}
    names |= {a.asname or a.name for n in tree.body if isinstance(n, (ast.Import, ast.ImportFrom)) for a in n.names}
    names |= {t.id for n in tree.body if isinstance(n, ast.Assign) for t in n.targets if isinstance(t, ast.Name)}
    if fn_name not in names:
        raise SpecError(f"{where}: entry {entry!r}: module {mod_name!r} has no function {fn_name!r}")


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


def _parse_stage(name: str, raw: Any, at: Callable[..., str], root: Path) -> list[Stage]:
    """One ``stages:`` entry -> the stage, or one stage per matrix instance."""
    where = f"{at('stages', name)}: stages.{name}"
    if not re.fullmatch(r"[A-Za-z0-9_][A-Za-z0-9_.-]*", str(name)):
        raise SpecError(f"{where}: a stage name is letters, digits, '_', '.', '-' ('@' names matrix instances)")
    if not isinstance(raw, dict):
        raise SpecError(f"{where}: expected a mapping")
    bad = set(raw) - {"entry", "params", "matrix", "deps", "optional_deps", "outs"}
    if bad:
        k = sorted(bad)[0]
        raise SpecError(f"{at('stages', name, k)}: stages.{name}.{k}: unknown key (known: entry, params, matrix, "
                        "deps, optional_deps, outs)")
    if "entry" not in raw or not isinstance(raw["entry"], str):
        raise SpecError(f"{where}.entry: missing (expected 'package.module:function')")
    params = raw.get("params") or {}
    if not isinstance(params, dict):
        raise SpecError(f"{at('stages', name, 'params')}: stages.{name}.params: expected a mapping")
    deps = [_norm_rel(d, f"{at('stages', name, 'deps', str(i))}: stages.{name}.deps[{i}]")
            for i, d in enumerate(_str_list(raw.get("deps"), f"{where}.deps"))]
    optional = [_norm_rel(d, f"{at('stages', name, 'optional_deps', str(i))}: stages.{name}.optional_deps[{i}]")
                for i, d in enumerate(_str_list(raw.get("optional_deps"), f"{where}.optional_deps"))]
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
    if "matrix" not in raw:
        return [Stage(name=name, entry=raw["entry"], params=params, deps=deps, outs=outs, base=name,
                      optional_deps=optional)]
    matrix = raw["matrix"]
    mwhere = f"{at('stages', name, 'matrix')}: stages.{name}.matrix"
    if not isinstance(matrix, dict) or not matrix:
        raise SpecError(f"{mwhere}: expected a non-empty mapping of instance name -> params")
    out = []
    for key, iparams in matrix.items():
        iwhere = f"{at('stages', name, 'matrix', key)}: stages.{name}.matrix.{key}"
        if not INSTANCE_NAME.fullmatch(key) or key in (".", ".."):
            raise SpecError(f"{iwhere}: instance name {key!r} is not a valid path part "
                            "(letters, digits, '_', '.', '-'; it names artifacts/{name}/<instance>/)")
        if iparams is not None and not isinstance(iparams, dict):
            raise SpecError(f"{iwhere}: expected a mapping of params (or nothing)")
        iouts = [f"artifacts/{name}/{key}/" + str(PurePosixPath(*PurePosixPath(o).parts[2:])) for o in outs]
        out.append(Stage(name=f"{name}@{key}", entry=raw["entry"], params=params, deps=list(deps), outs=iouts,
                         base=name, instance=key, instance_params=dict(iparams or {}),
                         optional_deps=list(optional)))
    return out


def _expand_paths(st: Stage, key: str, paths: list[str], stages: dict[str, Stage], matrices: dict[str, list[str]],
                  at: Callable[..., str]) -> list[tuple[str, int]]:
    """``artifacts/<matrix>/*/<out>`` -> that out of every instance, in matrix order; each with its list index."""
    out: list[tuple[str, int]] = []
    for i, d in enumerate(paths):
        parts = PurePosixPath(d).parts
        if "*" not in d:
            out.append((d, i))
            continue
        loc = f"{at('stages', st.base, key, str(i))}: stages.{st.base}.{key}[{i}]"
        if len(parts) < 4 or parts[0] != "artifacts" or parts[2] != "*" or "*" in d.replace("/*/", "/", 1):
            raise SpecError(f"{loc}: {d!r}: a wildcard dep is artifacts/<matrix>/*/<out>")
        if parts[1] not in matrices:
            raise SpecError(f"{loc}: {d!r}: {parts[1]!r} is not a matrix stage")
        rest = str(PurePosixPath(*parts[3:]))
        out += [(f"{stages[inst].folder}/{rest}", i) for inst in matrices[parts[1]]]
    return out


def _expand_deps(stages: dict[str, Stage], matrices: dict[str, list[str]], at: Callable[..., str]
                 ) -> dict[str, list[tuple[str, int]]]:
    """Expand the wildcards of deps and optional_deps; returns stage -> [(optional dep, its index)]."""
    optional = {}
    for st in stages.values():
        st.deps = [d for d, _ in _expand_paths(st, "deps", st.deps, stages, matrices, at)]
        optional[st.name] = _expand_paths(st, "optional_deps", st.optional_deps, stages, matrices, at)
        st.optional_deps = [d for d, _ in optional[st.name]]
    return optional


def load(path: Path | None = None, *, import_entries: bool = False) -> PipelineSpec:
    """Load and validate pipeline.yaml (found upward from the cwd when ``path`` is None).

    Entries are checked in their source; ``import_entries`` also imports every config class and
    validates every profile's params (``pipeline run`` does that only once it has something to run).
    """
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
    unknown_top = set(data) - {"stages", "profiles", "default_profile", "default_targets"}
    if unknown_top:
        k = sorted(unknown_top)[0]
        raise SpecError(f"{at(k)}: unknown top-level key {k!r} (known: default_profile, default_targets, profiles, "
                        "stages)")
    raw_stages = data.get("stages") or {}
    if not isinstance(raw_stages, dict) or not raw_stages:
        raise SpecError(f"{at('stages')}: 'stages' must be a non-empty mapping")

    stages: dict[str, Stage] = {}
    matrices: dict[str, list[str]] = {}
    for name, raw in raw_stages.items():
        parsed = _parse_stage(name, raw, at, root)
        _check_entry_source(parsed[0].entry, f"{at('stages', name, 'entry')}: stages.{name}.entry", root)
        if parsed[0].instance is not None:
            matrices[name] = [st.name for st in parsed]
        stages.update((st.name, st) for st in parsed)
    optional = _expand_deps(stages, matrices, at)

    spec = PipelineSpec(root=root, path=path, stages=stages, profiles={}, default_profile="cpu", lines=lines,
                        matrices=matrices)

    # deps -> edges; a dep that no stage produces must exist on disk
    for name, st in stages.items():
        for d in st.deps:
            loc = f"{at('stages', st.base, 'deps')}: stages.{st.base}.deps"
            prod = spec.producer_of(d)
            if prod == name:
                raise SpecError(f"{loc}: {d!r} is the stage's own out")
            if prod is None:
                if not (root / d).exists():
                    raise SpecError(f"{loc}: unknown dep {d!r}: no stage declares it as an out and no such file exists")
            elif prod not in st.upstream:
                st.upstream.append(prod)

    # optional deps -> ordering edges only; they may be absent, so an unknown one under artifacts/ (written by
    # stages alone) is what a typo looks like, and one that overlaps a dep would be hashed and required twice
    for name, st in stages.items():
        for d, i in optional[name]:
            loc = f"{at('stages', st.base, 'optional_deps', str(i))}: stages.{st.base}.optional_deps[{i}]"
            for dep in st.deps:
                a, b = PurePosixPath(d), PurePosixPath(dep)
                if a == b or b in a.parents or a in b.parents:
                    raise SpecError(f"{loc}: {d!r} is also a dep ({dep!r}); list it in deps or optional_deps, not both")
            if st.optional_deps.count(d) > 1:
                raise SpecError(f"{loc}: {d!r} is listed twice")
            prod = spec.producer_of(d)
            if prod == name:
                raise SpecError(f"{loc}: {d!r} is the stage's own out")
            if prod is None and PurePosixPath(d).parts[:1] == ("artifacts",):
                raise SpecError(f"{loc}: unknown optional dep {d!r}: no stage declares it as an out "
                                "(only stages write under artifacts/)")
            if prod is not None and prod not in st.upstream and prod not in st.after:
                st.after.append(prod)

    # topological order (Kahn), reporting a cycle by its members
    order: list[str] = []
    indeg = {n: len(s.upstream) + len(s.after) for n, s in stages.items()}
    ready = [n for n in stages if indeg[n] == 0]
    while ready:
        n = ready.pop(0)
        order.append(n)
        for m, s in stages.items():
            if n in s.upstream or n in s.after:
                indeg[m] -= 1
                if indeg[m] == 0:
                    ready.append(m)
    if len(order) != len(stages):
        cyc = [n for n in stages if n not in order]
        raise SpecError(f"{at('stages', stages[cyc[0]].base)}: dependency cycle among stages: "
                        f"{' -> '.join(cyc + cyc[:1])}")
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
            if sname not in stages and sname not in matrices:
                raise SpecError(f"{at('profiles', pname, sname)}: profiles.{pname}.{sname}: unknown stage {sname!r}")
            if not isinstance(sparams, dict):
                raise SpecError(f"{at('profiles', pname, sname)}: profiles.{pname}.{sname}: expected a mapping")
        spec.profiles[pname] = {k: dict(v or {}) for k, v in pdata.items()}
    spec.profiles.setdefault("cpu", {})
    spec.default_profile = str(data.get("default_profile", "cpu"))
    if spec.default_profile not in spec.profiles:
        raise SpecError(f"{at('default_profile')}: default_profile {spec.default_profile!r} is not a declared profile")
    targets = data.get("default_targets")
    if targets is not None:
        if not isinstance(targets, list) or not all(isinstance(t, str) for t in targets):
            raise SpecError(f"{at('default_targets')}: default_targets: expected a list of stage names")
        spec.default_targets = spec.expand(targets, f"{at('default_targets')}: default_targets")

    if import_entries:
        spec.validate()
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
