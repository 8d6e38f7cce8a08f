"""A rigless server on this machine: ``rigless serve`` as a child process.

For scripts, tests and the Blender add-on's "start a local server": the server listens on a
free loopback port (port 0 lets the kernel choose; the chosen port is read from the server's
``serving`` log line) and is stopped with SIGTERM (it drains, then exits 0)::

    with rigless.LocalServer() as server:
        client = rigless.Client(server.address)
        ...

The ``rigless`` binary is found as $RIGLESS_BINARY, the build tree's (for a package imported
from build/<preset>/python), ``<prefix>/bin/rigless`` beside the installed package, or on
PATH. It serves the shipped model unless ``model`` names another weights file.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import tempfile
import time
from pathlib import Path
from typing import IO, Mapping, Optional, Union

from . import _build_info
from .errors import Error, UnavailableError

__all__ = ["LocalServer", "find_binary"]

PathLike = Union[str, "os.PathLike[str]"]


def find_binary() -> Path:
    """The ``rigless`` command line (see the module's docstring for where it is looked for).

    Raises rigless.FileNotFoundError naming every place looked at.
    """
    candidates = []
    if os.environ.get("RIGLESS_BINARY"):
        candidates.append(Path(os.environ["RIGLESS_BINARY"]))
    if _build_info.BUILD_BINARY:
        candidates.append(Path(_build_info.BUILD_BINARY))
    # <prefix>/lib/python3[.X]/dist-packages/rigless/server.py -> <prefix>/bin/rigless
    here = Path(__file__).resolve()
    if len(here.parents) > 4:
        candidates.append(here.parents[4] / "bin" / "rigless")
    on_path = shutil.which("rigless")
    if on_path:
        candidates.append(Path(on_path))
    for candidate in candidates:
        if candidate.is_file() and os.access(candidate, os.X_OK):
            return candidate
    from .errors import FileNotFoundError as MissingFile

    raise MissingFile(
        "cannot find the rigless command line (looked at "
        + (", ".join(str(c) for c in candidates) or "nothing")
        + "); install rigless (cmake --install) or set RIGLESS_BINARY",
        code="NOT_FOUND",
    )


class LocalServer:
    """``rigless serve`` on 127.0.0.1, started at construction, stopped by stop() or ``with``.

    Args:
        model: weights file (default: the shipped model the binary finds itself).
        port: 0 (default) for a free port.
        threads: worker threads (default: the server's, one per core).
        binary: the ``rigless`` binary (default: find_binary()).
        flags: more server flags, e.g. ``{"max-frames-per-stream": 1000}``.
        timeout: seconds to wait for it to serve (loading the default model takes ~1 s).

    Attributes: ``address`` ("127.0.0.1:PORT"), ``port``, ``process``, ``log_path`` (its
    JSON log lines).
    """

    def __init__(
        self,
        model: Optional[PathLike] = None,
        *,
        port: int = 0,
        threads: Optional[int] = None,
        binary: Optional[PathLike] = None,
        flags: Optional[Mapping[str, object]] = None,
        timeout: float = 60.0,
    ) -> None:
        self.binary = Path(binary) if binary is not None else find_binary()
        command = [
            str(self.binary),
            "serve",
            f"--listen=127.0.0.1:{port}",
            "--metrics-listen=",
            "--drain-delay=0",
            "--grace=5",
        ]
        if model is not None:
            command.append(f"--model={os.fspath(model)}")
        if threads is not None:
            command.append(f"--threads={threads}")
        for name, value in (flags or {}).items():
            command.append(f"--{name}={value}")
        self.command = command
        self._log_dir = tempfile.TemporaryDirectory(prefix="rigless-server-")
        self.log_path = Path(self._log_dir.name) / "server.log"
        # Every flag is also a RIGLESS_* variable: the caller's must not change this server.
        env = {k: v for k, v in os.environ.items() if not k.startswith("RIGLESS_")}
        if "RIGLESS_MODEL" in os.environ and model is None:
            env["RIGLESS_MODEL"] = os.environ["RIGLESS_MODEL"]
        self._log: IO[bytes] = open(self.log_path, "wb")
        self.process = subprocess.Popen(
            command, stdin=subprocess.DEVNULL, stdout=self._log, stderr=self._log, env=env
        )
        self.port = 0
        try:
            self.port = self._wait_serving(timeout)
        except BaseException:
            self.stop()
            raise
        self.address = f"127.0.0.1:{self.port}"

    def _wait_serving(self, timeout: float) -> int:
        deadline = time.monotonic() + timeout
        while True:
            for line in self.log_text().splitlines():
                try:
                    event = json.loads(line)
                except json.JSONDecodeError:
                    continue
                if event.get("event") == "serving":
                    return int(event["port"])
            if self.process.poll() is not None:
                raise Error(
                    f"rigless serve exited with {self.process.returncode} before serving:\n"
                    + self.log_text(),
                    code="FAILED_PRECONDITION",
                )
            if time.monotonic() > deadline:
                raise UnavailableError(
                    f"rigless serve did not serve within {timeout} s:\n" + self.log_text(),
                    code="UNAVAILABLE",
                )
            time.sleep(0.05)

    def log_text(self) -> str:
        """What the server has logged (JSON lines)."""
        return self.log_path.read_text(errors="replace") if self.log_path.exists() else ""

    @property
    def running(self) -> bool:
        return self.process.poll() is None

    def stop(self, timeout: float = 20.0) -> int:
        """SIGTERM, wait for the drain (SIGKILL after `timeout` s); returns the exit status."""
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGTERM)
            try:
                self.process.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
        if not self._log.closed:
            self._log.close()
        return int(self.process.returncode)

    def __enter__(self) -> "LocalServer":
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def __del__(self) -> None:
        process = getattr(self, "process", None)
        if process is not None and process.poll() is None:
            process.kill()
            process.wait()

    def __repr__(self) -> str:
        state = "running" if self.running else f"exited {self.process.returncode}"
        return f"rigless.LocalServer({self.address if self.port else '?'}, {state})"
