"""Shared paths of the Python tests (run by .ci/run: `pytest tests/python`)."""

import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
EGG = REPO / "scenarios" / "egg.toml"
# The MuJoCo example is imported by the closed-loop tests.
sys.path.insert(0, str(REPO / "examples" / "python"))
