"""The README's Python section runs as written, from the repository root."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def python_blocks(section: str) -> list:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    start = text.index(f"## {section}\n")
    end = text.find("\n## ", start + 1)
    return re.findall(r"```python\n(.*?)```", text[start:end if end > 0 else None], re.S)


def test_readme_python_section_runs_as_written(tmp_path):
    blocks = python_blocks("Python")
    assert blocks, "the README's Python section has no python block"
    script = tmp_path / "readme_python.py"
    script.write_text("\n".join(blocks))
    env = dict(os.environ, PYTHONPATH=str(ROOT / "src"), MPLBACKEND="Agg")
    res = subprocess.run([sys.executable, str(script)], cwd=ROOT, capture_output=True, text=True, env=env,
                         timeout=300)
    assert res.returncode == 0, res.stderr[-3000:]
    # it calibrated the bundled example: X printed by the summary and by the closed form
    assert "X = gripper_T_cam" in res.stdout
    assert "Traceback" not in res.stderr


def test_readme_python_block_builds_a_and_b_and_loads_with_handeye_io():
    code = "\n".join(python_blocks("Python"))
    assert "handeye.io" in code and "examples/eye_in_hand/robot.csv" in code
    assert re.search(r"^A = ", code, re.M) and re.search(r"^B = ", code, re.M)
