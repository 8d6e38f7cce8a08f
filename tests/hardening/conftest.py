"""Fixtures of tests/hardening: see hardening.py (the shared helpers live there)."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from hardening import hard_timeout, protos, server_binary  # noqa: E402,F401  (fixtures)
