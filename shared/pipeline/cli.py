"""The ``pipeline`` command: run, status, dag, verify."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import click

from shared.pipeline import activity, runner
from shared.pipeline import spec as spec_mod
from shared.pipeline.status import MISSING, STALE, UP_TO_DATE, StatusChecker

RUNNING = "running"
_STATE_STYLE = {UP_TO_DATE: "green", STALE: "yellow", MISSING: "red", RUNNING: "cyan"}


def _load(ctx: click.Context) -> spec_mod.PipelineSpec:
    root = ctx.obj["root"]
    path = (Path(root) / "pipeline.yaml") if root else None
    return spec_mod.load(path)


def _fail(exc: Exception) -> None:
    click.echo(f"error: {exc}", err=True)
    sys.exit(getattr(exc, "exit_code", 1))


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.option("-C", "--dir", "root", type=click.Path(file_okay=False, exists=True), default=None,
              help="Repository folder holding pipeline.yaml (default: search upward from the cwd).")
@click.pass_context
def main(ctx: click.Context, root: str | None) -> None:
    """Declarative stage pipeline with hashed artifacts (see pipeline.yaml and pipeline.lock)."""
    ctx.obj = {"root": root}


@main.command("run")
@click.argument("stages", nargs=-1)
@click.option("--to", "to", default=None, help="Run this stage and whatever upstream of it is stale.")
@click.option("--force", "-f", is_flag=True, help="Run the selected stages even if up-to-date.")
@click.option("--profile", "-p", default=None, help="Param profile: smoke, cpu (default) or paper.")
@click.option("-s", "--set", "sets", multiple=True, metavar="STAGE.KEY=VALUE",
              help="Override one param for this run (repeatable); the value is parsed as YAML.")
@click.option("--dry-run", is_flag=True, help="Show what would run, run nothing.")
@click.pass_context
def run_cmd(ctx: click.Context, stages: tuple[str, ...], to: str | None, force: bool, profile: str | None,
            sets: tuple[str, ...], dry_run: bool) -> None:
    """Run what is stale, in dependency order (the semantics of `dvc repro`).

    \b
    pipeline run                 every stale or missing stage
    pipeline run --to train      train and whatever upstream of it is stale
    pipeline run terrain_gen     terrain_gen (and its upstream) if stale, then its
                                 downstream stages that are stale once it has rebuilt
    pipeline run --force X       X and its downstream, stale or not
    pipeline run -s train.seed=3 override a param for this run (recorded in the lock)

    A stage runs in its own process and writes into artifacts/.tmp/; its outputs
    replace artifacts/<stage>/ only if it succeeds. Its log is artifacts/<stage>/log.txt.
    """
    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

    console = Console(stderr=True)
    try:
        spec = _load(ctx)  # reads pipeline.yaml only: the run imports config classes once something is stale
        overrides = spec_mod.parse_overrides(sets)
        with Progress(TextColumn("{task.description}"), BarColumn(), TextColumn("{task.percentage:>3.0f}%"),
                      TimeElapsedColumn(), TextColumn("eta"), TimeRemainingColumn(), console=console,
                      transient=True) as bar:
            inner: dict[str, int] = {}

            def on_progress(stage: str, ev: dict) -> None:
                key = f"{stage}:{ev.get('desc', '')}"
                if key not in inner:
                    inner[key] = bar.add_task(f"  {stage}: {ev.get('desc', '')}", total=ev.get("total"))
                bar.update(inner[key], completed=ev.get("completed", 0), total=ev.get("total"))

            overall: list[int] = []

            def on_stage(stage: str, i: int, n: int) -> None:
                for t in list(inner.values()):
                    bar.remove_task(t)
                inner.clear()
                if not overall:
                    overall.append(bar.add_task("stages", total=n))
                bar.update(overall[0], completed=i, description=f"stage {stage} ({i + 1}/{n})")

            ran = runner.run(spec, list(stages), to, force, profile, overrides, dry_run=dry_run,
                             report=lambda m: bar.console.print(m, highlight=False),
                             on_progress=on_progress, on_stage=on_stage)
        if not dry_run:
            console.print(f"ran {len(ran)} stage(s)" + (f": {', '.join(ran)}" if ran else ""), highlight=False)
    except (spec_mod.SpecError, runner.RunError) as exc:
        _fail(exc)


@main.command("status")
@click.option("--profile", "-p", default=None, help="Compare against this profile's params.")
@click.option("--json", "as_json", is_flag=True, help="Machine-readable output.")
@click.pass_context
def status_cmd(ctx: click.Context, profile: str | None, as_json: bool) -> None:
    """Each stage's state (up-to-date, stale, missing) and the reasons."""
    try:
        spec = _load(ctx)
        if profile is not None and profile not in spec.profiles:
            raise spec_mod.SpecError(f"--profile: unknown profile {profile!r} (profiles: {', '.join(spec.profiles)})")
        states = StatusChecker(spec, profile, {}, runner.cache_for(spec.root)).all()
    except (spec_mod.SpecError, runner.RunError, ValueError) as exc:
        _fail(exc)
        return
    live = activity.current(spec.root / runner.STATE_DIR)
    busy = live.get("stage") if live else None
    if as_json:
        out = {}
        for n, s in states.items():
            out[n] = s.to_json()
            if n == busy:  # the lock's view until the run publishes: state "running", the last state kept
                out[n] = {**out[n], "state": RUNNING, "last_state": s.state, "running": live}
        run = {"pid": live["pid"], "started_at": live["started_at"], "stage": busy} if live else None
        click.echo(json.dumps({"stages": out, "run": run}, indent=1))
        return
    if live:
        click.echo(f"a `pipeline run` is in progress: PID {live['pid']}, started {live['started_at']}")
    for name, s in states.items():
        if name == busy:
            click.echo(click.style(f"{name}: {activity.describe(live)}", fg=_STATE_STYLE[RUNNING]))
            click.echo(f"    before this run: {s.state}" + (f"; log: {live['log']}" if live.get("log") else ""))
            continue
        click.echo(click.style(f"{name}: {s.state}", fg=_STATE_STYLE[s.state]))
        for r in s.reasons:
            click.echo(f"    {r}")
        for n in s.notes:
            click.echo(click.style(f"    ({n})", dim=True))


@main.command("dag")
@click.option("--mermaid", is_flag=True, help="Print a mermaid flowchart instead of text.")
@click.pass_context
def dag_cmd(ctx: click.Context, mermaid: bool) -> None:
    """The stage graph, in dependency order."""
    try:
        spec = _load(ctx)
    except spec_mod.SpecError as exc:
        _fail(exc)
        return
    if mermaid:
        # mermaid ids cannot hold '@': train@mlp is node train__mlp labelled "train@mlp", inside a subgraph
        ident = {n: n.replace("@", "__").replace(".", "_").replace("-", "_") for n in spec.stages}
        click.echo("flowchart TD")
        for name, st in spec.stages.items():
            if st.instance is None:
                click.echo(f"    {ident[name]}[{name}]")
        for matrix, insts in spec.matrices.items():
            click.echo(f"    subgraph {matrix}_matrix[\"{matrix} (matrix)\"]")
            for n in insts:
                click.echo(f"        {ident[n]}[\"{n}\"]")
            click.echo("    end")
        for name, st in spec.stages.items():
            for up in st.upstream:
                click.echo(f"    {ident[up]} --> {ident[name]}")
            for up in st.after:  # an optional dep: ordering only
                click.echo(f"    {ident[up]} -. optional .-> {ident[name]}")
        return
    for name, st in spec.stages.items():
        ups = ", ".join(st.upstream) if st.upstream else "(source)"
        opt = f"  (optional: {', '.join(st.after)})" if st.after else ""
        click.echo(f"{name}  <- {ups}{opt}")
        for o in st.outs:
            click.echo(f"    -> {o}")


@main.command("verify")
@click.pass_context
def verify_cmd(ctx: click.Context) -> None:
    """Rehash every artifact against pipeline.lock; exit 1 naming any mismatching file."""
    try:
        spec = _load(ctx)
        problems = runner.verify(spec)
    except (spec_mod.SpecError, ValueError) as exc:
        _fail(exc)
        return
    if problems:
        for p in problems:
            click.echo(p, err=True)
        click.echo(f"verify: {len(problems)} problem(s)", err=True)
        sys.exit(1)
    click.echo("verify: all artifacts match pipeline.lock")


if __name__ == "__main__":
    main()
