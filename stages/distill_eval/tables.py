"""The paper's tables from eval.parquet: success per terrain type (Tables 1 and 3), target-near ratio and
tracking velocity (Table 2), success per noise setting; each figure with its 95% interval and episode count.
Beside them, survival and progress toward the goal per type: where success is 0, they say how far off it is.

Success is a proportion: its interval is Wilson's score interval. Target-near ratio and tracking
velocity are per-episode means: their interval is mean +- 1.96 standard errors.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import pyarrow as pa

Z95 = 1.959963984540054
"""Two-sided 95% normal quantile."""
# section headings that the harness (stage.py) and the tables stage (compare.py) share
SURVIVAL_HEADING = "## Survival (%) to the timeout per terrain type"
PROGRESS_HEADING = ("## Progress toward the goal (m) per terrain type: how much nearer the episode ended than it "
                    "began (success needs the goal distance less the goal radius)")
SPEED_AFTER_GOAL_HEADING = ("## Speed after the goal (m/s) per terrain type: net base displacement from the arrival "
                            "to the episode's end, per second, over the episodes that arrived (a robot that stops "
                            "as commanded: ~0)")


def wilson(successes: int, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval (low, high) of a binomial proportion; (0, 1) for n = 0."""
    if n == 0:
        return 0.0, 1.0
    p = successes / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return max(0.0, centre - half), min(1.0, centre + half)


def mean_interval(values: list[float]) -> tuple[float, float, float]:
    """(mean, low, high): mean +- 1.96 standard errors (the sample std, n - 1)."""
    n = len(values)
    if n == 0:
        return math.nan, math.nan, math.nan
    m = sum(values) / n
    if n == 1:
        return m, m, m
    sd = math.sqrt(sum((v - m) ** 2 for v in values) / (n - 1))
    h = Z95 * sd / math.sqrt(n)
    return m, m - h, m + h


def _rows(table: pa.Table) -> list[dict]:
    return table.select([c for c in table.column_names if c not in ("path_x", "path_y")]).to_pylist()


def success_table(table: pa.Table, models: list[str], noise: str, types: list[str]) -> list[dict]:
    """One record per model: success % per type and over all episodes, with Wilson bounds and counts."""
    rows = [r for r in _rows(table) if r["noise"] == noise]
    return [_success_record(m, [r for r in rows if r["model"] == m], types) for m in models]


def _success_record(label: str, episodes: list[dict], types: list[str]) -> dict:
    """Success % of ``episodes`` per type and over all of them, with Wilson bounds and counts."""
    rec: dict = {"model": label}
    for t in [*types, "mean"]:
        sel = episodes if t == "mean" else [r for r in episodes if r["terrain_type"] == t]
        k, n = sum(r["success"] for r in sel), len(sel)
        lo, hi = wilson(k, n)
        rec[t] = {"value": 100.0 * k / n if n else math.nan, "low": 100 * lo, "high": 100 * hi, "n": n}
    return rec


def metric_table(table: pa.Table, models: list[str], noise: str) -> list[dict]:
    """Table 2: target-near ratio and tracking velocity per model, mean with its 95% interval and count."""
    rows = [r for r in _rows(table) if r["noise"] == noise]
    out = []
    for m in models:
        mine = [r for r in rows if r["model"] == m]
        rec: dict = {"model": m}
        for k in ("target_near_ratio", "tracking_vel"):
            v, lo, hi = mean_interval([r[k] for r in mine])
            rec[k] = {"value": v, "low": lo, "high": hi, "n": len(mine)}
        out.append(rec)
    return out


def survival_table(table: pa.Table, models: list[str], noise: str, types: list[str]) -> list[dict]:
    """Survival % (episodes that ran to the timeout) per model and type, with Wilson bounds and counts."""
    rows = [r for r in _rows(table) if r["noise"] == noise]
    out = []
    for m in models:
        rec: dict = {"model": m}
        for t in [*types, "mean"]:
            sel = [r for r in rows if r["model"] == m and (t == "mean" or r["terrain_type"] == t)]
            k, n = sum(r["termination"] == "timeout" for r in sel), len(sel)
            lo, hi = wilson(k, n)
            rec[t] = {"value": 100.0 * k / n if n else math.nan, "low": 100 * lo, "high": 100 * hi, "n": n}
        out.append(rec)
    return out


def progress_table(table: pa.Table, models: list[str], noise: str, types: list[str]) -> list[dict]:
    """Mean progress toward the goal (m) per model and type, with its 95% interval and count."""
    return mean_table(table, models, noise, types, "progress")


def speed_after_goal_table(table: pa.Table, models: list[str], noise: str, types: list[str]) -> list[dict]:
    """Mean base speed after reaching the goal (m/s) per model and type, over the episodes that reached it."""
    return mean_table(table, models, noise, types, "speed_after_goal")


def mean_table(table: pa.Table, models: list[str], noise: str, types: list[str], column: str) -> list[dict]:
    """Mean of ``column`` per model and type, with its 95% interval and count; NaN values are left out."""
    rows = [r for r in _rows(table) if r["noise"] == noise]
    out = []
    for m in models:
        rec: dict = {"model": m}
        for t in [*types, "mean"]:
            sel = [r[column] for r in rows if r["model"] == m and (t == "mean" or r["terrain_type"] == t)
                   and not math.isnan(r[column])]
            v, lo, hi = mean_interval(sel)
            rec[t] = {"value": v, "low": lo, "high": hi, "n": len(sel)}
        out.append(rec)
    return out


def noise_table(table: pa.Table, model: str, settings: list[str], types: list[str]) -> list[dict]:
    """Success % per noise setting (rows) and terrain type (columns) for one model."""
    out = []
    for s in settings:
        rec = success_table(table, [model], s, types)[0]
        rec["model"] = s
        out.append(rec)
    return out


def row_table(table: pa.Table, model: str, noise: str, types: list[str]) -> list[dict]:
    """Success % per difficulty row (rows, labelled with the difficulty) and terrain type for one model."""
    rows = [r for r in _rows(table) if r["noise"] == noise and r["model"] == model]
    out = []
    for row in sorted({r["row"] for r in rows}):
        mine = [r for r in rows if r["row"] == row]
        out.append(_success_record(f"row {row} (d {min(r['difficulty'] for r in mine):.2f})", mine, types))
    return out


def _fmt(cell: dict, digits: int = 1, scale: float = 1.0) -> str:
    if cell["n"] == 0 or math.isnan(cell["value"]):
        return "n/a (0)"
    v, lo, hi = (cell[k] * scale for k in ("value", "low", "high"))
    return f"{v:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}] ({cell['n']})"


def markdown(records: list[dict], columns: list[str], headers: list[str], first: str = "Method",
             digits: int = 1) -> str:
    """A markdown table: one row per record, cells 'value [low, high] (n)'."""
    lines = ["| " + " | ".join([first, *headers]) + " |", "|" + "---|" * (len(headers) + 1)]
    for r in records:
        lines.append("| " + " | ".join([r["model"], *(_fmt(r[c], digits) for c in columns)]) + " |")
    return "\n".join(lines)


def write_csv(path: Path, sections: list[tuple[str, list[dict], list[str]]]) -> None:
    """tables.csv: long form, one line per (table, model, column) with value, low, high, episodes."""
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["table", "model", "column", "value", "low", "high", "episodes"])
        for name, records, columns in sections:
            for r in records:
                for c in columns:
                    cell = r[c]
                    w.writerow([name, r["model"], c, f"{cell['value']:.6g}", f"{cell['low']:.6g}",
                                f"{cell['high']:.6g}", cell["n"]])


TERRAIN_HEADERS: dict[str, str] = {
    "boxes": "Boxes", "walk_over_obstacles": "Walk Over Obstacles", "climb_slope": "Climb Slope",
    "rough_ground": "Rough ground", "up_stairs": "Up Stairs", "climb_down": "Climb Down",
    "down_stairs": "Down stairs", "climb_up": "Climb Up", "gaps_crossing": "Gaps Crossing", "mean": "Mean",
}
"""The paper's column headers of Tables 1 and 3, per terrain type key."""


def _tex(text: str) -> str:
    return text.replace("\\", "\\textbackslash{}").replace("&", "\\&").replace("%", "\\%").replace("_", "\\_")


def latex(records: list[dict], columns: list[str], headers: list[str], first: str = "Model/Terrain",
          digits: int = 1, percent: bool = True, bold_best: bool = True) -> str:
    """A LaTeX ``tabular`` in the paper's layout (booktabs rules): 'value% [low, high] (n)' per cell,
    the best value of each column in bold."""
    best = {c: max((r[c]["value"] for r in records if not math.isnan(r[c]["value"])), default=math.nan)
            for c in columns}
    unit = "\\%" if percent else ""
    lines = ["\\begin{tabular}{l" + "c" * len(columns) + "}", "\\toprule",
             " & ".join([first, *(_tex(h) for h in headers)]) + " \\\\", "\\midrule"]
    for r in records:
        cells = []
        for c in columns:
            cell = r[c]
            if cell["n"] == 0 or math.isnan(cell["value"]):
                cells.append("n/a")
                continue
            v = f"{cell['value']:.{digits}f}{unit}"
            ties_all = all(r[c]["value"] == best[c] for r in records)  # nothing to single out
            if bold_best and not ties_all and cell["value"] == best[c]:
                v = f"\\textbf{{{v}}}"
            cells.append(f"{v} {{\\scriptsize[{cell['low']:.{digits}f}, {cell['high']:.{digits}f}] ({cell['n']})}}")
        lines.append(" & ".join([_tex(r["model"]), *cells]) + " \\\\")
    lines += ["\\bottomrule", "\\end{tabular}"]
    return "\n".join(lines)
