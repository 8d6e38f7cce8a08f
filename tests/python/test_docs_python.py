"""docs/service.md's "Calling it from Python": its shell block (stubs from the protos) and
its Python block, run as written against a real rigless-server (the session's, from
conftest.py). The page used to recommend grpc_cli, which Debian does not ship."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # only for annotations: the fixtures hand the objects over
    from conftest import ServerProcess

REPO = Path(__file__).resolve().parents[2]
REPLICA = "pytest-replica"  # conftest.py's shared server


def section_blocks() -> tuple[str, str]:
    text = (REPO / "docs" / "service.md").read_text()
    section = text.split("## Calling it from Python", 1)[1].split("\n## ", 1)[0]
    (shell,) = re.findall(r"```sh\n(.*?)```", section, re.DOTALL)
    (python,) = re.findall(r"```python\n(.*?)```", section, re.DOTALL)
    return shell, python


def test_the_documented_python_client_works(server: "ServerProcess", tmp_path: Path) -> None:
    shell, python = section_blocks()
    assert "grpc_cli" not in shell + python
    # The shell block runs in the repository root and writes stubs/; here stubs/ is a
    # temporary folder, so nothing is left in the checkout.
    stubs = tmp_path / "stubs"
    generated = subprocess.run(["bash", "-e", "-c", shell.replace("stubs", str(stubs))], cwd=REPO,
                               capture_output=True, text=True, timeout=120)
    assert generated.returncode == 0, generated.stdout + generated.stderr
    script = tmp_path / "client.py"
    script.write_text(python)
    env = {**os.environ, "RIGLESS_SERVER": server.address}
    run = subprocess.run([sys.executable, str(script)], cwd=tmp_path, env=env,
                         capture_output=True, text=True, timeout=60)
    assert run.returncode == 0, run.stdout + run.stderr
    print(run.stdout)
    assert "health: SERVING" in run.stdout, run.stdout
    assert f"replica {REPLICA}" in run.stdout, run.stdout
    assert f"not cached: ['{'0' * 64}']" in run.stdout, run.stdout
    assert "INVALID_ARGUMENT INVALID_REQUEST mesh_ids[0]" in run.stdout, run.stdout
