"""Runs the Blender tests inside Blender (pytest, Debian's, on Blender's Python 3.11):

    tests/blender/run [pytest args]          # the launcher: a throw-away user folder, then
    blender -b --factory-startup --python-exit-code 1 --python tests/blender/run.py -- [args]

The exit status is pytest's. docs/blender.md says what the tests check.
"""

import sys
from pathlib import Path

import pytest

args = sys.argv[sys.argv.index("--") + 1 :] if "--" in sys.argv else []
here = Path(__file__).resolve().parent
sys.exit(pytest.main([str(here), "-p", "no:cacheprovider", "-q", "-rs", *args]))
