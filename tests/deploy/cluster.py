"""A rigless cluster on one machine: N rigless-server replicas behind HAProxy, scraped by Prometheus.

Used by tests/deploy/test_multi_replica.py and bench/load/run.py. Standard library only.

Every process started here is registered in `_LIVE` and stopped (SIGTERM, wait, SIGKILL) by
`Cluster.stop()`, by a `weakref.finalize` on the cluster and by an `atexit` hook, so an
exception, a failed assertion or an interrupted run leaves nothing behind. Every wait has a
deadline and every subprocess call a timeout.

Ports: the replicas choose their own (port 0; the chosen ports are read from their
`{"event":"serving","port":N,"metrics_port":M}` log line). HAProxy and Prometheus cannot, so
they get ports that were free a moment before (`free_port`).

HAProxy runs deploy/haproxy/haproxy.cfg unchanged; only its environment variables differ from
a deployment (see `HAProxy`). Prometheus gets a generated prometheus.yml in a temporary folder.
"""

from __future__ import annotations

import atexit
import contextlib
import json
import os
import re
import shutil
import signal
import socket
import subprocess
import threading
import time
import urllib.error
import urllib.parse
import urllib.request
import weakref
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Iterator

REPO = Path(__file__).resolve().parents[2]
MODEL = REPO / "models" / "tiny" / "model.safetensors"
DEPLOY_HAPROXY_CFG = REPO / "deploy" / "haproxy" / "haproxy.cfg"

GRACE_SECONDS = 5  # --grace of the replicas
START_TIMEOUT_SECONDS = 60  # a replica loads the tiny model in well under a second
STOP_TIMEOUT_SECONDS = GRACE_SECONDS + 10  # SIGTERM → exit; SIGKILL after that


def build_dir() -> Path:
    """$RIGLESS_BUILD_DIR (relative paths are taken from the repository root) or build/release."""
    path = Path(os.environ.get("RIGLESS_BUILD_DIR", "build/release"))
    return path if path.is_absolute() else REPO / path


def server_binary() -> Path:
    return build_dir() / "server" / "rigless-server"


def rigless_binary() -> Path:
    return build_dir() / "tools" / "rigless" / "rigless"


def load_binary() -> Path:
    return build_dir() / "bench" / "rigless_load"


def haproxy_binary() -> str | None:
    return shutil.which("haproxy") or (
        "/usr/sbin/haproxy" if os.access("/usr/sbin/haproxy", os.X_OK) else None
    )


def prometheus_binary() -> str | None:
    return shutil.which("prometheus") or (
        "/usr/bin/prometheus" if os.access("/usr/bin/prometheus", os.X_OK) else None
    )


def missing_prerequisites(need_prometheus: bool = True) -> list[str]:
    """What is missing to run a cluster, each with how to get it (empty: nothing)."""
    out = []
    for path, target in ((server_binary(), "rigless-server"), (rigless_binary(), "rigless"),
                         (load_binary(), "rigless_load")):
        if not (path.is_file() and os.access(path, os.X_OK)):
            out.append(
                f"{path} is not built (cmake --preset release && cmake --build --preset release "
                f"--target {target}, or point RIGLESS_BUILD_DIR at a build folder that has it)"
            )
    if not MODEL.is_file():
        out.append(f"model {MODEL} is missing (it is checked in; is the checkout complete?)")
    if haproxy_binary() is None:
        out.append("haproxy is not installed (apt-get install haproxy)")
    if not DEPLOY_HAPROXY_CFG.is_file():
        out.append(f"{DEPLOY_HAPROXY_CFG} is missing (is the checkout complete?)")
    if need_prometheus and prometheus_binary() is None:
        out.append("prometheus is not installed (apt-get install prometheus)")
    for name in ("/usr/share/assimp/models/X/BCN_Epileptic.X", "/usr/share/assimp/models/X/Testwuson.X"):
        if not Path(name).is_file():
            out.append(f"{name} (rigless_load's default meshes) is missing (apt-get install assimp-testmodels)")
    return out


def free_port() -> int:
    """A loopback TCP port that was free just now (for the processes that cannot take port 0)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_for(what: str, predicate, timeout: float, interval: float = 0.1, detail=None) -> Any:
    """Polls `predicate` until it returns something truthy; AssertionError after `timeout` s."""
    deadline = time.monotonic() + timeout
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() > deadline:
            extra = f"\n{detail()}" if detail is not None else ""
            raise AssertionError(f"timed out after {timeout:.0f} s waiting for {what}{extra}")
        time.sleep(interval)


def http_get(url: str, timeout: float = 5.0) -> str:
    with urllib.request.urlopen(url, timeout=timeout) as response:
        return response.read().decode("utf-8", errors="replace")


def tail(path: Path, lines: int = 40) -> str:
    try:
        return "\n".join(path.read_text(errors="replace").splitlines()[-lines:])
    except OSError as e:
        return f"({path}: {e})"


# ---------------------------------------------------------------------------------------
# Processes

_LIVE: "set[Process]" = set()  # strong references: a process nobody holds is still stopped
_LIVE_LOCK = threading.Lock()


class Process:
    """A child process with its output in a log file; stop() is SIGTERM, wait, SIGKILL."""

    def __init__(self, name: str, command: list[str], log_path: Path, env: dict[str, str] | None = None,
                 cwd: Path = REPO):
        self.name = name
        self.command = command
        self.log_path = log_path
        log_path.parent.mkdir(parents=True, exist_ok=True)
        with open(log_path, "ab") as log:
            self.popen = subprocess.Popen(
                command, cwd=cwd, env=env, stdin=subprocess.DEVNULL, stdout=log, stderr=log,
                start_new_session=True,  # a ^C to pytest reaches pytest, which then stops us
            )
        with _LIVE_LOCK:
            _LIVE.difference_update([p for p in _LIVE if not p.running()])
            _LIVE.add(self)

    @property
    def pid(self) -> int:
        return self.popen.pid

    def running(self) -> bool:
        return self.popen.poll() is None

    def log_text(self) -> str:
        try:
            return self.log_path.read_text(errors="replace")
        except OSError:
            return ""

    def kill(self) -> None:
        """SIGKILL (a crash, as far as everyone else can tell) and reap."""
        if self.running():
            self.popen.kill()
        try:
            self.popen.wait(timeout=10)
        except subprocess.TimeoutExpired:
            pass

    def stop(self, timeout: float = STOP_TIMEOUT_SECONDS) -> int | None:
        """SIGTERM, wait up to `timeout` s, then SIGKILL; the exit status (-9 after a SIGKILL)."""
        if self.running():
            try:
                self.popen.send_signal(signal.SIGTERM)
                self.popen.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                self.popen.kill()
                try:
                    self.popen.wait(timeout=10)
                except subprocess.TimeoutExpired:
                    pass
        return self.popen.returncode


def stop_all(processes: Iterable[Process], timeout: float = STOP_TIMEOUT_SECONDS) -> None:
    """SIGTERM to all first (they drain in parallel), then wait for each, SIGKILL stragglers."""
    procs = [p for p in processes if p.running()]
    for p in procs:
        try:
            p.popen.send_signal(signal.SIGTERM)
        except ProcessLookupError:
            pass
    deadline = time.monotonic() + timeout
    for p in procs:
        try:
            p.popen.wait(timeout=max(0.1, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            p.popen.kill()
            try:
                p.popen.wait(timeout=10)
            except subprocess.TimeoutExpired:
                pass


def interrupt_on_sigterm() -> None:
    """Makes SIGTERM raise KeyboardInterrupt (main thread), so that a runner killed with
    SIGTERM (timeout(1), a CI job cancelled) unwinds through the cleanup paths instead of
    dying with its children still running. Python's default for SIGTERM skips atexit."""

    def handler(signum, frame):
        raise KeyboardInterrupt(f"signal {signum}")

    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, handler)


@contextlib.contextmanager
def alarm_after(seconds: int) -> Iterator[None]:
    """Raises TimeoutError in the main thread once `seconds` have passed inside the block
    (SIGALRM): the tests' hard bound per test, on top of every wait's own deadline."""

    def expired(signum, frame):
        raise TimeoutError(f"test ran past {seconds} s")

    previous = signal.signal(signal.SIGALRM, expired)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)


@atexit.register
def _stop_leftovers() -> None:
    with _LIVE_LOCK:
        live = list(_LIVE)
    stop_all(live, timeout=5)


# ---------------------------------------------------------------------------------------
# Prometheus text format

_SAMPLE = re.compile(r'^([a-zA-Z_:][a-zA-Z0-9_:]*)(\{[^}]*\})?\s+(\S+)')
_LABEL = re.compile(r'([a-zA-Z_][a-zA-Z0-9_]*)="((?:[^"\\]|\\.)*)"')


def parse_metrics(text: str) -> dict[tuple[str, tuple[tuple[str, str], ...]], float]:
    """{(name, ((label, value), ...)): value} of a text-format 0.0.4 exposition."""
    out = {}
    for line in text.splitlines():
        if not line or line.startswith("#"):
            continue
        m = _SAMPLE.match(line)
        if not m:
            continue
        labels = tuple(sorted(_LABEL.findall(m.group(2) or "")))
        try:
            out[(m.group(1), labels)] = float(m.group(3))
        except ValueError:
            continue
    return out


def metric_sum(samples: dict, name: str, **labels: str) -> float:
    """Sum of the samples of `name` whose labels include `labels`."""
    want = set(labels.items())
    return sum(v for (n, ls), v in samples.items() if n == name and want <= set(ls))


# ---------------------------------------------------------------------------------------
# Replicas


@dataclass
class Replica:
    name: str
    process: Process
    port: int = 0
    metrics_port: int = 0
    serving: dict[str, Any] = field(default_factory=dict)

    @property
    def address(self) -> str:
        return f"127.0.0.1:{self.port}"

    @property
    def metrics_address(self) -> str:
        return f"127.0.0.1:{self.metrics_port}"

    def running(self) -> bool:
        return self.process.running()

    def events(self) -> list[dict[str, Any]]:
        out = []
        for line in self.process.log_text().splitlines():
            try:
                out.append(json.loads(line))
            except json.JSONDecodeError:
                continue
        return out

    def metrics(self, timeout: float = 5.0) -> dict:
        """Its /metrics, parsed (scraped directly, not through Prometheus)."""
        return parse_metrics(http_get(f"http://{self.metrics_address}/metrics", timeout=timeout))

    def metric(self, name: str, **labels: str) -> float:
        return metric_sum(self.metrics(), name, **labels)


def start_replica(folder: Path, name: str, port: int = 0, metrics_port: int = 0,
                  threads: int = 1, extra_flags: dict[str, object] | None = None,
                  model: Path = MODEL) -> Replica:
    """Starts rigless-server on 127.0.0.1 and waits for its "serving" log line.

    RIGLESS_* variables are removed from its environment: every flag can also be set through
    one, and an exported one would change what the caller sees.
    """
    flags: dict[str, object] = {
        "listen": f"127.0.0.1:{port}",
        "metrics-listen": f"127.0.0.1:{metrics_port}",
        "model": model,
        "threads": threads,
        "grace": GRACE_SECONDS,
        "replica": name,
        **(extra_flags or {}),
    }
    command = [str(server_binary()), *(f"--{k}={v}" for k, v in flags.items())]
    env = {k: v for k, v in os.environ.items() if not k.startswith("RIGLESS_")}
    log_path = folder / f"{name}.log"
    # A restarted replica appends to the same log; only lines after this offset count.
    offset = log_path.stat().st_size if log_path.exists() else 0
    process = Process(name, command, log_path, env=env)
    replica = Replica(name, process)

    def since_start() -> str:
        try:
            return log_path.read_bytes()[offset:].decode(errors="replace")
        except OSError:
            return ""

    def serving() -> dict[str, Any] | None:
        text = since_start()
        for line in text.splitlines():
            try:
                event = json.loads(line)
            except json.JSONDecodeError:
                continue
            if event.get("event") == "serving":
                return event
        if not process.running():
            raise AssertionError(
                f"rigless-server {name} exited with {process.popen.returncode} before serving:\n"
                f"{text}")
        return None

    try:
        replica.serving = wait_for(f"rigless-server {name} to log 'serving'", serving,
                                   START_TIMEOUT_SECONDS, 0.05, since_start)
    except BaseException:
        process.stop()
        raise
    replica.port = int(replica.serving["port"])
    replica.metrics_port = int(replica.serving["metrics_port"])
    return replica


# ---------------------------------------------------------------------------------------
# HAProxy
#
# deploy/haproxy/haproxy.cfg is the configuration every deployment uses; a local run only sets
# its environment variables (loopback ports, a socket in the cluster's folder, replica slots
# RIGLESS_PROXY_SERVER_1..8). It is run as it is, so the tests check the shipped file.


def _deploy_config_text() -> str:
    return DEPLOY_HAPROXY_CFG.read_text()


def haproxy_backend() -> str:
    """Name of the backend holding the replicas in deploy/haproxy/haproxy.cfg."""
    m = re.search(r"^backend\s+(\S+)", _deploy_config_text(), re.M)
    if not m:
        raise AssertionError(f"{DEPLOY_HAPROXY_CFG} has no backend section")
    return m.group(1)


def haproxy_slots() -> dict[int, str]:
    """{slot i: HAProxy server name} of the static replica slots (RIGLESS_PROXY_SERVER_<i>)."""
    found = re.findall(r'^\s*server\s+(\S+)\s+"\$\{RIGLESS_PROXY_SERVER_(\d+)\}"',
                       _deploy_config_text(), re.M)
    if not found:
        raise AssertionError(f"{DEPLOY_HAPROXY_CFG} has no RIGLESS_PROXY_SERVER_<i> slots")
    return {int(slot): name for name, slot in found}


def hash_balance_factor() -> int | None:
    m = re.search(r"^\s*hash-balance-factor\s+(\d+)", _deploy_config_text(), re.M)
    return int(m.group(1)) if m else None


class HAProxy:
    """haproxy -db (foreground, no master) on deploy/haproxy/haproxy.cfg, replicas in slots
    1..N (replicas[i] in slot i + 1, so a replica keeps its slot, server id and hash-ring
    points across reloads and restarts).

    reload(): a graceful reload with new variables (a scale-out): a new process takes the
    listening sockets over through the admin socket (-x, `expose-fd listeners`) and tells
    the old one (-sf) to stop accepting and exit when its connections are done. A reload
    through the master (-W, SIGUSR2) would re-read the file with the master's unchanged
    environment, so it could not add a replica slot.
    """

    def __init__(self, folder: Path, replicas: list[Replica], check_inter: str = "250ms"):
        self.folder = folder
        self.port = free_port()
        self.stats_port = free_port()
        self.socket_path = folder / "haproxy.sock"
        self.check_inter = check_inter
        self.backend = haproxy_backend()
        self.slots = haproxy_slots()
        self.generation = 0
        self.old: list[Process] = []  # processes replaced by a reload
        self.process = self._start(replicas, previous=None)

    @property
    def address(self) -> str:
        return f"127.0.0.1:{self.port}"

    def server_name(self, index: int) -> str:
        """HAProxy's name for replicas[index]."""
        return self.slots[index + 1]

    def environment(self, replicas: list[Replica]) -> dict[str, str]:
        if len(replicas) > len(self.slots):
            raise AssertionError(f"{DEPLOY_HAPROXY_CFG} has {len(self.slots)} replica slots, "
                                 f"not {len(replicas)}")
        env = {k: v for k, v in os.environ.items() if not k.startswith("RIGLESS_PROXY_")}
        env.update({
            "RIGLESS_PROXY_LISTEN": self.address,
            "RIGLESS_PROXY_STATS": f"127.0.0.1:{self.stats_port}",
            "RIGLESS_PROXY_SOCKET": str(self.socket_path),
            "RIGLESS_PROXY_CHECK_INTER": self.check_inter,
        })
        for i, r in enumerate(replicas):
            env[f"RIGLESS_PROXY_SERVER_{i + 1}"] = r.address
        return env

    def _start(self, replicas: list[Replica], previous: Process | None) -> Process:
        self.generation += 1
        binary = haproxy_binary()
        env = self.environment(replicas)
        config = str(DEPLOY_HAPROXY_CFG)
        check = subprocess.run([binary, "-c", "-f", config], env=env, capture_output=True,
                               text=True, timeout=30)
        if check.returncode != 0:
            raise AssertionError(f"haproxy -c -f {config} failed:\n{check.stdout}{check.stderr}")
        command = [binary, "-db", "-f", config]
        if previous is not None:
            command += ["-x", str(self.socket_path), "-sf", str(previous.pid)]
        (self.folder / f"haproxy.{self.generation}.env").write_text("".join(
            f"{k}={v}\n" for k, v in sorted(env.items()) if k.startswith("RIGLESS_PROXY_")))
        process = Process(f"haproxy.{self.generation}", command, self.folder / "haproxy.log",
                          env=env)
        names = {self.server_name(i) for i in range(len(replicas))}

        def ready() -> bool:
            if not process.running():
                raise AssertionError(f"haproxy exited with {process.popen.returncode}:\n"
                                     f"{tail(process.log_path)}")
            # The set of names tells the new process's answer from the old one's (during a
            # reload both may answer on the socket for a moment). "UP" exactly: a process
            # starts with its servers at "UP 1/2" (assumed up, no check passed yet).
            status = self.server_status()
            return set(status) == names and all(s == "UP" for s in status.values())

        try:
            wait_for("haproxy with every replica UP", ready, 30, 0.05,
                     lambda: f"{self.server_status()}\n{tail(process.log_path)}")
        except BaseException:
            process.stop(5)
            raise
        return process

    def reload(self, replicas: list[Replica], old_exit_timeout: float = 10.0) -> bool:
        """Graceful reload with `replicas` (see the class comment). Returns once the new
        process serves with all of them UP; True if the old one has exited by then or within
        `old_exit_timeout` s (it waits for its connections to end; the config's
        hard-stop-after bounds that, and stop() ends it in any case)."""
        previous = self.process
        self.old.append(previous)
        self.process = self._start(replicas, previous)
        try:
            previous.popen.wait(timeout=old_exit_timeout)
            return True
        except subprocess.TimeoutExpired:
            return False

    def restart(self, replicas: list[Replica]) -> None:
        """SIGKILL (a crashed or restarted proxy: every connection through it breaks), then a
        new process on the same ports and configuration; returns once every replica is UP."""
        self.process.kill()
        self.socket_path.unlink(missing_ok=True)
        self.process = self._start(replicas, previous=None)

    def command(self, line: str, timeout: float = 5.0) -> str:
        """One command on the runtime API ("show stat", "show servers state", ...)."""
        with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as s:
            s.settimeout(timeout)
            s.connect(str(self.socket_path))
            s.sendall(line.encode() + b"\n")
            chunks = []
            while True:
                chunk = s.recv(65536)
                if not chunk:
                    break
                chunks.append(chunk)
        return b"".join(chunks).decode(errors="replace")

    def stat(self) -> dict[str, dict[str, str]]:
        """`show stat` rows of the backend's servers: {server name: {column: value}}."""
        try:
            text = self.command("show stat")
        except OSError:
            return {}
        lines = [l for l in text.splitlines() if l.strip()]
        if not lines or not lines[0].startswith("# "):
            return {}
        header = lines[0][2:].split(",")
        out = {}
        for line in lines[1:]:
            row = dict(zip(header, line.split(",")))
            if row.get("pxname") == self.backend and row.get("svname") not in ("BACKEND", None):
                out[row["svname"]] = row
        return out

    def server_status(self) -> dict[str, str]:
        """{server name: UP / DOWN / MAINT / ...}."""
        return {name: row.get("status", "") for name, row in self.stat().items()}

    def wait_status(self, index: int, status: str, timeout: float = 20.0) -> None:
        """Waits until replicas[index]'s server has exactly `status` ("UP": a check passed)."""
        name = self.server_name(index)
        wait_for(f"haproxy to see {name} {status}",
                 lambda: self.server_status().get(name) == status, timeout, 0.05,
                 lambda: str(self.server_status()))

    def processes(self) -> list[Process]:
        return [self.process, *self.old]

    def stop(self) -> None:
        stop_all(self.processes(), timeout=10)


def _raise(process: Process) -> bool:
    raise AssertionError(
        f"{process.name} exited with {process.popen.returncode}:\n{tail(process.log_path)}")


# ---------------------------------------------------------------------------------------
# Prometheus


class Prometheus:
    """prometheus scraping the replicas' metrics ports every second (file_sd: set_targets()
    rewrites the target file and Prometheus picks it up without a restart)."""

    def __init__(self, folder: Path, replicas: list[Replica]):
        self.folder = folder
        self.port = free_port()
        self.targets_path = folder / "targets.json"
        self.set_targets(replicas)
        config = folder / "prometheus.yml"
        config.write_text(f"""# Generated by tests/deploy/cluster.py
global:
  scrape_interval: 1s
  scrape_timeout: 1s
  evaluation_interval: 1s
scrape_configs:
  - job_name: rigless
    file_sd_configs:
      - files: ["{self.targets_path}"]
        refresh_interval: 1s
""")
        self.process = Process("prometheus", [
            prometheus_binary(),
            f"--config.file={config}",
            f"--storage.tsdb.path={folder / 'tsdb'}",
            f"--web.listen-address=127.0.0.1:{self.port}",
            "--storage.tsdb.retention.time=1h",
            "--log.level=warn",
        ], folder / "prometheus.log", cwd=folder)

        def ready() -> bool:
            if not self.process.running():
                _raise(self.process)
            try:
                return "Ready" in http_get(f"{self.url}/-/ready", timeout=2)
            except (OSError, urllib.error.URLError):
                return False

        try:
            wait_for("prometheus to be ready", ready, 60, 0.2, lambda: tail(self.process.log_path))
        except BaseException:
            self.process.stop(10)
            raise

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def set_targets(self, replicas: list[Replica]) -> None:
        groups = [{"targets": [r.metrics_address], "labels": {"replica": r.name}} for r in replicas]
        tmp = self.targets_path.with_suffix(".tmp")
        tmp.write_text(json.dumps(groups, indent=1))
        os.replace(tmp, self.targets_path)  # atomic: Prometheus never reads half a file

    def query(self, expr: str) -> list[dict[str, Any]]:
        """The result vector of an instant query: [{"metric": {...}, "value": [ts, "v"]}, ...]."""
        url = f"{self.url}/api/v1/query?" + urllib.parse.urlencode({"query": expr})
        body = json.loads(http_get(url, timeout=5))
        if body.get("status") != "success":
            raise AssertionError(f"prometheus query {expr!r} failed: {body}")
        return body["data"]["result"]

    def stop(self) -> None:
        self.process.stop(15)


# ---------------------------------------------------------------------------------------
# The cluster


class Cluster:
    """Replicas r1..rN on loopback, HAProxy in front, optionally Prometheus scraping them."""

    def __init__(self, folder: Path, replicas: int = 3, prometheus: bool = True,
                 threads: int = 1, model: Path = MODEL):
        folder.mkdir(parents=True, exist_ok=True)
        self.folder = folder
        self.threads = threads
        self.replicas: list[Replica] = []
        self.haproxy: HAProxy | None = None
        self.prometheus: Prometheus | None = None
        self._all: list[Process] = []  # every process, for the finalizer (which must not hold self)
        self._finalizer = weakref.finalize(self, _stop_processes, self._all)
        try:
            for i in range(replicas):
                self.replicas.append(start_replica(folder, f"r{i + 1}", threads=threads,
                                                   model=model))
                self._track()
            self.haproxy = HAProxy(folder, self.replicas)
            self._track()
            if prometheus:
                (folder / "prometheus").mkdir(exist_ok=True)
                self.prometheus = Prometheus(folder / "prometheus", self.replicas)
        except BaseException:
            self.stop()
            raise

    def _track(self) -> None:
        procs = [r.process for r in self.replicas]
        if self.haproxy is not None:
            procs += self.haproxy.processes()
        if self.prometheus is not None:
            procs.append(self.prometheus.process)
        self._all[:] = procs

    @property
    def address(self) -> str:
        assert self.haproxy is not None
        return self.haproxy.address

    def replica(self, name: str) -> Replica:
        return next(r for r in self.replicas if r.name == name)

    def live_replicas(self) -> list[Replica]:
        return [r for r in self.replicas if r.running()]

    def add_replica(self) -> Replica:
        """Starts r<N+1>, reloads HAProxy with it (gracefully) and adds it to Prometheus."""
        replica = start_replica(self.folder, f"r{len(self.replicas) + 1}", threads=self.threads)
        self.replicas.append(replica)
        self._track()
        self.haproxy.reload(self.replicas)
        if self.prometheus is not None:
            self.prometheus.set_targets(self.replicas)
        self._track()
        return replica

    def restart_replica(self, name: str) -> Replica:
        """Starts a stopped/killed replica again on the same ports; waits until HAProxy has it UP."""
        old = self.replica(name)
        old.process.stop()
        new = wait_for(f"{name} to restart on ports {old.port}/{old.metrics_port}",
                       lambda: _try_start(self.folder, name, old.port, old.metrics_port, self.threads),
                       30, 0.5)
        self.replicas[self.replicas.index(old)] = new
        self._track()
        self.haproxy.wait_status(self.replicas.index(new), "UP")
        return new

    def restart_proxy(self) -> None:
        """HAProxy killed and started again on the same port (HAProxy.restart)."""
        self.haproxy.restart(self.replicas)
        self._track()

    def stop(self) -> None:
        self._track()
        if self.haproxy is not None:
            self.haproxy.stop()
        if self.prometheus is not None:
            self.prometheus.stop()
        stop_all([r.process for r in self.replicas])
        self._finalizer.detach()


def _try_start(folder: Path, name: str, port: int, metrics_port: int, threads: int) -> Replica | None:
    """start_replica, or None when the ports are not free yet (the killed process's sockets)."""
    try:
        return start_replica(folder, name, port, metrics_port, threads)
    except AssertionError as e:
        if "exited" in str(e):
            return None
        raise


def _stop_processes(processes: list[Process]) -> None:
    stop_all(list(processes), timeout=5)


# ---------------------------------------------------------------------------------------
# rigless_load


@dataclass
class LoadResult:
    returncode: int
    output: str
    summary: dict[str, Any]  # the --json file ({} if it was not written)

    def describe(self) -> str:
        return f"rigless_load exited with {self.returncode}:\n{self.output}\njson: {self.summary}"


def load_command(server: str, json_path: Path, streams: int, rounds: int, frames: int,
                 targets: int, window: int | None = None, attempts: int | None = None) -> list[str]:
    command = [str(load_binary()), "--server", server, "--streams", str(streams),
               "--rounds", str(rounds), "--frames", str(frames), "--targets", str(targets),
               "--json", str(json_path)]
    if window is not None:
        command += ["--window", str(window)]
    if attempts is not None:  # per call / broken stream (rigless_load --attempts)
        command += ["--attempts", str(attempts)]
    return command


class LoadRun:
    """`rigless_load` in the background; result() waits for it (with a timeout)."""

    def __init__(self, server: str, json_path: Path, timeout: float, **kwargs):
        self.json_path = json_path
        self.timeout = timeout
        json_path.unlink(missing_ok=True)
        self.log_path = json_path.with_suffix(".log")
        self.log_path.unlink(missing_ok=True)
        env = {k: v for k, v in os.environ.items() if not k.startswith("RIGLESS_")}
        self.process = Process("rigless-load", load_command(server, json_path, **kwargs),
                               self.log_path, env=env)
        self.started = time.monotonic()

    def result(self) -> LoadResult:
        remaining = max(1.0, self.timeout - (time.monotonic() - self.started))
        try:
            code = self.process.popen.wait(timeout=remaining)
        except subprocess.TimeoutExpired:
            self.process.kill()
            raise AssertionError(
                f"rigless_load did not finish in {self.timeout:.0f} s:\n{self.process.log_text()}")
        summary = {}
        if self.json_path.is_file():
            try:
                summary = json.loads(self.json_path.read_text())
            except json.JSONDecodeError:
                summary = {}
        return LoadResult(code, self.process.log_text(), summary)


def run_load(server: str, json_path: Path, timeout: float = 120, **kwargs) -> LoadResult:
    return LoadRun(server, json_path, timeout, **kwargs).result()


def targets_by_replica(replicas: Iterable[Replica], since: dict[str, int] | None = None
                       ) -> dict[str, dict[str, int]]:
    """{target name ("load target 3"): {replica: StreamTransfer calls}} from the replicas' logs.

    A replica logs `mesh_uploaded` (short id, name) when it gets a mesh and `stream_done`
    (short source/target ids) when a stream ends; `since` = {replica: events to skip}
    (event_counts() before a run) restricts it to one run.
    """
    names: dict[str, str] = {}
    out: dict[str, dict[str, int]] = {}
    for r in replicas:
        events = r.events()
        for e in events:
            if e.get("event") == "mesh_uploaded" and e.get("name"):
                names[e["mesh"]] = e["name"]
        for e in events[(since or {}).get(r.name, 0):]:
            if e.get("event") == "stream_done":
                target = e.get("target", "?")
                out.setdefault(target, {}).setdefault(r.name, 0)
                out[target][r.name] += 1
    return {names.get(t, t): v for t, v in sorted(out.items(), key=lambda kv: _target_key(names.get(kv[0], kv[0])))}


def _target_key(name: str) -> tuple[int, str]:
    m = re.search(r"(\d+)$", name)
    return (int(m.group(1)) if m else 1 << 30, name)


def event_counts(replicas: Iterable[Replica]) -> dict[str, int]:
    return {r.name: len(r.events()) for r in replicas}
