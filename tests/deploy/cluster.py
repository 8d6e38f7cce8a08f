"""A rigless cluster on one machine: N rigless-server replicas behind HAProxy, scraped by Prometheus.

Used by tests/deploy/test_multi_replica.py and bench/load/run.py. Standard library only.

Every process started here is registered in `_LIVE` and stopped (SIGTERM, wait, SIGKILL) by
`Cluster.stop()`, by a `weakref.finalize` on the cluster and by an `atexit` hook, so an
exception, a failed assertion or an interrupted run leaves nothing behind. Every wait has a
deadline and every subprocess call a timeout.

Ports: the replicas choose their own (port 0; the chosen ports are read from their
`{"event":"serving","port":N,"metrics_port":M}` log line). HAProxy and Prometheus cannot, so
they get a port that was free a moment before (`free_port`).

The HAProxy configuration is generated (`haproxy_config`) because a local run needs things a
deployment does not: loopback addresses, one server line per replica with its own metrics
port for the health check, a stats socket in a temporary folder. If deploy/haproxy/haproxy.cfg
exists, the routing directives (balance, hash-type, hash-balance-factor) are the same as there;
`deploy_hash_balance_factor()` reads the factor from it.
"""

from __future__ import annotations

import atexit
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
from typing import Any, Iterable

REPO = Path(__file__).resolve().parents[2]
MODEL = REPO / "models" / "tiny" / "model.safetensors"
DEPLOY_HAPROXY_CFG = REPO / "deploy" / "haproxy" / "haproxy.cfg"

GRACE_SECONDS = 5  # --grace of the replicas
START_TIMEOUT_SECONDS = 60  # a replica loads the tiny model in well under a second
STOP_TIMEOUT_SECONDS = GRACE_SECONDS + 10  # SIGTERM → exit; SIGKILL after that
HAPROXY_BACKEND = "rigless"
DEFAULT_HASH_BALANCE_FACTOR = 150  # when deploy/haproxy/haproxy.cfg does not say


def build_dir() -> Path:
    """$RIGLESS_BUILD_DIR (relative paths are taken from the repository root) or build/release."""
    path = Path(os.environ.get("RIGLESS_BUILD_DIR", "build/release"))
    return path if path.is_absolute() else REPO / path


def server_binary() -> Path:
    return build_dir() / "server" / "rigless-server"


def rigless_binary() -> Path:
    return build_dir() / "tools" / "rigless" / "rigless"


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
    for path, target in ((server_binary(), "rigless-server"), (rigless_binary(), "rigless")):
        if not (path.is_file() and os.access(path, os.X_OK)):
            out.append(
                f"{path} is not built (cmake --preset release && cmake --build --preset release "
                f"--target {target}, or point RIGLESS_BUILD_DIR at a build folder that has it)"
            )
    if not MODEL.is_file():
        out.append(f"model {MODEL} is missing (it is checked in; is the checkout complete?)")
    if haproxy_binary() is None:
        out.append("haproxy is not installed (apt-get install haproxy)")
    if need_prometheus and prometheus_binary() is None:
        out.append("prometheus is not installed (apt-get install prometheus)")
    for name in ("/usr/share/assimp/models/X/BCN_Epileptic.X", "/usr/share/assimp/models/X/Testwuson.X"):
        if not Path(name).is_file():
            out.append(f"{name} (rigless load's default meshes) is missing (apt-get install assimp-testmodels)")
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

_LIVE: "weakref.WeakSet[Process]" = weakref.WeakSet()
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
                  threads: int = 1, extra_flags: dict[str, object] | None = None) -> Replica:
    """Starts rigless-server on 127.0.0.1 and waits for its "serving" log line.

    RIGLESS_* variables are removed from its environment: every flag can also be set through
    one, and an exported one would change what the caller sees.
    """
    flags: dict[str, object] = {
        "listen": f"127.0.0.1:{port}",
        "metrics-listen": f"127.0.0.1:{metrics_port}",
        "model": MODEL.relative_to(REPO),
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

    def serving() -> dict[str, Any] | None:
        text = process.log_text()[offset:]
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
                                   START_TIMEOUT_SECONDS, 0.05, lambda: process.log_text()[offset:])
    except BaseException:
        process.stop()
        raise
    replica.port = int(replica.serving["port"])
    replica.metrics_port = int(replica.serving["metrics_port"])
    return replica


# ---------------------------------------------------------------------------------------
# HAProxy


def deploy_hash_balance_factor() -> int:
    """hash-balance-factor of deploy/haproxy/haproxy.cfg (its env default if it uses one)."""
    try:
        text = DEPLOY_HAPROXY_CFG.read_text()
    except OSError:
        return DEFAULT_HASH_BALANCE_FACTOR
    m = re.search(r"^\s*hash-balance-factor\s+(\S+)", text, re.M)
    if not m:
        return DEFAULT_HASH_BALANCE_FACTOR
    value = m.group(1).strip('"')
    if value.isdigit():
        return int(value)
    var = re.match(r"\$\{?([A-Za-z_][A-Za-z0-9_]*)\}?", value)
    if var:  # "${VAR}": the default it is given in the file's comments/env, else ours
        if var.group(1) in os.environ and os.environ[var.group(1)].isdigit():
            return int(os.environ[var.group(1)])
        d = re.search(rf"{var.group(1)}\D{{0,40}}?(?:default|=)\D{{0,10}}(\d+)", text)
        if d:
            return int(d.group(1))
    return DEFAULT_HASH_BALANCE_FACTOR


def haproxy_config(port: int, replicas: list[Replica], stats_socket: Path,
                   hash_balance_factor: int) -> str:
    """HAProxy in front of `replicas`: h2c in, h2c out, a target's calls to one replica.

    - `balance hdr(x-rigless-target)` + `hash-type consistent`: every call of a target (the
      client sends its mesh id in x-rigless-target on HasMeshes, UploadMesh and
      StreamTransfer) lands on the same replica, which therefore has it prepared; adding a
      replica moves only the targets that now hash to it.
    - `hash-balance-factor`: bounded load, no replica gets more than factor % of the mean.
    - Health check: GET /healthz on the replica's metrics port (HTTP/1.1), every 250 ms,
      one failure marks it down, so a killed replica stops getting calls within ~0.3 s.
    - `retries 3` + `option redispatch 1`: a call whose connection is refused (the replica
      died before the check noticed) is sent to another replica instead of failing.
    - Server ids are fixed (r<i> has id i), so the hash ring of the old replicas is the same
      after a reload that adds one.
    - The stats socket is level admin with `expose-fd listeners`, so a reload (`-x socket
      -sf oldpid`) takes over the listening socket without refusing a connection.
    """
    servers = "\n".join(
        f"    server {r.name} {r.address} id {int(re.sub(r'[^0-9]', '', r.name) or i + 1)} "
        f"check port {r.metrics_port}"
        for i, r in enumerate(replicas))
    return f"""# Generated by tests/deploy/cluster.py for a local multi-process run.
global
    stats socket {stats_socket} mode 600 level admin expose-fd listeners
    stats timeout 10s
    hard-stop-after 20s
    log stderr format raw local0 info

defaults
    mode http
    log global
    log-format "%ci:%cp %b/%s %ST %Tt %{{+Q}}[capture.req.hdr(0)] %HP"
    timeout connect 1s
    timeout client 300s
    timeout server 300s
    timeout http-request 10s
    retries 3
    option redispatch 1

frontend grpc
    bind 127.0.0.1:{port} proto h2
    capture request header x-rigless-target len 12
    default_backend {HAPROXY_BACKEND}

backend {HAPROXY_BACKEND}
    balance hdr(x-rigless-target)
    hash-type consistent
    hash-balance-factor {hash_balance_factor}
    option httpchk GET /healthz
    http-check expect status 200
    default-server proto h2 check-proto h1 inter 250ms fastinter 250ms downinter 250ms fall 1 rise 2
{servers}
"""


class HAProxy:
    """haproxy -db (foreground) with a generated config; reload() swaps in a new process."""

    def __init__(self, folder: Path, replicas: list[Replica], port: int | None = None,
                 hash_balance_factor: int | None = None):
        self.folder = folder
        self.port = port or free_port()
        self.socket_path = folder / "haproxy.sock"
        self.hash_balance_factor = hash_balance_factor or deploy_hash_balance_factor()
        self.generation = 0
        self.old: list[Process] = []  # processes replaced by a reload (they finish and exit)
        self.process = self._start(replicas, previous=None)

    @property
    def address(self) -> str:
        return f"127.0.0.1:{self.port}"

    @property
    def config_path(self) -> Path:
        return self.folder / f"haproxy.{self.generation}.cfg"

    def _start(self, replicas: list[Replica], previous: Process | None) -> Process:
        self.generation += 1
        self.config_path.write_text(
            haproxy_config(self.port, replicas, self.socket_path, self.hash_balance_factor))
        binary = haproxy_binary()
        check = subprocess.run([binary, "-c", "-f", str(self.config_path)],
                               capture_output=True, text=True, timeout=30)
        if check.returncode != 0:
            raise AssertionError(f"haproxy -c rejected {self.config_path}:\n{check.stdout}{check.stderr}")
        command = [binary, "-db", "-f", str(self.config_path)]
        if previous is not None:
            command += ["-x", str(self.socket_path), "-sf", str(previous.pid)]
        process = Process(f"haproxy.{self.generation}", command, self.folder / "haproxy.log")
        names = [r.name for r in replicas]
        try:
            wait_for("haproxy to answer on its stats socket with every server UP",
                     lambda: not process.running() and _raise(process) or
                     self._all_up(names, process), 30, 0.1,
                     lambda: f"{self.show_servers()}\n{tail(process.log_path)}")
        except BaseException:
            process.stop(5)
            raise
        return process

    def reload(self, replicas: list[Replica]) -> None:
        """Graceful reload with a regenerated config: a new haproxy takes the listening socket
        over (-x), the old one (-sf) stops accepting and exits once its connections are done."""
        previous = self.process
        self.process = self._start(replicas, previous)
        self.old.append(previous)
        try:
            previous.popen.wait(timeout=25)  # hard-stop-after 20s bounds it
        except subprocess.TimeoutExpired:
            previous.kill()

    def command(self, line: str, timeout: float = 5.0) -> str:
        """One command on the admin socket ("show stat", "show servers state", ...)."""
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

    def server_status(self) -> dict[str, str]:
        """{server name: UP / DOWN / MAINT / ...} of the backend, from `show stat`."""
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
            if row.get("pxname") == HAPROXY_BACKEND and row.get("svname") not in ("BACKEND", None):
                out[row["svname"]] = row.get("status", "")
        return out

    def show_servers(self) -> str:
        return json.dumps(self.server_status())

    def _all_up(self, names: list[str], process: Process) -> bool:
        status = self.server_status()
        return all(status.get(n, "").startswith("UP") for n in names) and set(status) == set(names)

    def wait_status(self, name: str, prefix: str, timeout: float = 20.0) -> None:
        wait_for(f"haproxy to see {name} {prefix}",
                 lambda: self.server_status().get(name, "").startswith(prefix), timeout, 0.05,
                 self.show_servers)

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
                 threads: int = 1, hash_balance_factor: int | None = None):
        self.folder = folder
        self.threads = threads
        self.replicas: list[Replica] = []
        self.haproxy: HAProxy | None = None
        self.prometheus: Prometheus | None = None
        self._all: list[Process] = []  # every process, for the finalizer (which must not hold self)
        self._finalizer = weakref.finalize(self, _stop_processes, self._all)
        try:
            for i in range(replicas):
                self.replicas.append(start_replica(folder, f"r{i + 1}", threads=threads))
                self._track()
            self.haproxy = HAProxy(folder, self.replicas, hash_balance_factor=hash_balance_factor)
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
        self.haproxy.wait_status(name, "UP")
        return new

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
# rigless load


@dataclass
class LoadResult:
    returncode: int
    output: str
    summary: dict[str, Any]  # the --json file ({} if it was not written)

    def describe(self) -> str:
        return f"rigless load exited with {self.returncode}:\n{self.output}\njson: {self.summary}"


def load_command(server: str, json_path: Path, streams: int, rounds: int, frames: int,
                 targets: int, window: int | None = None) -> list[str]:
    command = [str(rigless_binary()), "load", "--server", server, "--streams", str(streams),
               "--rounds", str(rounds), "--frames", str(frames), "--targets", str(targets),
               "--json", str(json_path)]
    if window is not None:
        command += ["--window", str(window)]
    return command


class LoadRun:
    """`rigless load` in the background; result() waits for it (with a timeout)."""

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
                f"rigless load did not finish in {self.timeout:.0f} s:\n{self.process.log_text()}")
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
