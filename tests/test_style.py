"""The code passes the project's ruff configuration (pyproject.toml): style is checked by the test command."""

import subprocess
import sys

from tests.helpers import ROOT


def test_ruff_passes():
    out = subprocess.run([sys.executable, "-m", "ruff", "check", "--no-cache", "lipcal", "tests", "tools", "notebooks"],
                         cwd=ROOT, capture_output=True, text=True)
    assert out.returncode == 0, out.stdout + out.stderr
