"""README's "The core from Python" block runs as written and does what its text says."""

from __future__ import annotations

import pathlib
import re
import shutil
import subprocess
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]


def readme_python_block() -> str:
    """The one ```python block under the README's "The core from Python" heading."""
    text = (ROOT / "README.md").read_text()
    section = text.split("### The core from Python", 1)[1].split("\n## ", 1)[0]
    blocks = re.findall(r"```python\n(.*?)```", section, flags=re.S)
    assert len(blocks) == 1, "the section should hold exactly one python block"
    return blocks[0]


@pytest.mark.skipif(shutil.which("gcc") is None, reason="the example's c core needs gcc")
def test_readme_core_example_converges_without_faults(tmp_path):
    script = tmp_path / "example.py"
    script.write_text(readme_python_block())
    run = subprocess.run([sys.executable, str(script)], cwd=tmp_path, capture_output=True, text=True,
                         timeout=600)
    assert run.returncode == 0, run.stderr
    numbers = [float(v) for v in re.findall(r"[-+]?\d+\.?\d*(?:e[-+]?\d+)?", run.stdout)]
    assert len(numbers) == 4, run.stdout  # three pose errors and the fault flags
    *error, flags = numbers
    assert max(abs(v) for v in error[:2]) < 1e-3 and abs(error[2]) < 1e-5  # converged, as the README says
    assert flags == 0.0
