"""Repository layering: no stage imports another stage; shared/ imports no stage."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _imports(path: Path) -> set[str]:
    """Every absolute module name a Python file imports (top level or inside functions)."""
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.add(node.module)
    return out


def test_no_stage_imports_another_stage_and_shared_imports_no_stage():
    stages = sorted(p.name for p in (ROOT / "stages").iterdir() if (p / "__init__.py").exists())
    assert {"motion_retarget", "terrain_gen", "train"} <= set(stages)
    bad = []
    for py in sorted(ROOT.glob("stages/*/**/*.py")):
        own = py.relative_to(ROOT / "stages").parts[0]
        for mod in _imports(py):
            parts = mod.split(".")
            if parts[0] == "stages" and len(parts) > 1 and parts[1] != own:
                bad.append(f"{py.relative_to(ROOT)} imports {mod}")
    for py in sorted(ROOT.glob("shared/**/*.py")):
        bad += [f"{py.relative_to(ROOT)} imports {m}" for m in _imports(py) if m.split(".")[0] == "stages"]
    assert not bad, "\n".join(bad)


def test_the_layout_check_sees_a_cross_stage_import(tmp_path):
    f = tmp_path / "x.py"
    f.write_text("def f():\n    from shared.models import ParkourFormer\n")
    assert "shared.models" in _imports(f)
