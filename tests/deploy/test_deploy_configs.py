"""Checks of everything under deploy/: Kubernetes (kustomize), HAProxy, Prometheus, Grafana.

- every YAML (all documents) and JSON file under deploy/ parses;
- the metric names: docs/service.md's table and server/service_metrics.cc list the same
  metrics with the same types; every PromQL expression in the alerts, the Grafana dashboard
  and the prometheus-adapter rule uses only metrics the server exports (plus Prometheus'
  own `up`), histograms only through _bucket/_sum/_count;
- Kubernetes base and both overlays (read from the files, and as rendered by
  `kubectl kustomize` when a kubectl is present: $KUBECTL or kubectl on PATH): native gRPC
  probes on 50051, preStop + RIGLESS_GRACE < terminationGracePeriodSeconds, only real
  RIGLESS_* variables, threads within the CPU limit, cache budgets within the memory limit,
  selectors that match, the HPA on a documented gauge that prometheus-adapter serves, the
  PodDisruptionBudgets, NetworkPolicies that open 50051 to the proxy only and 9090 to
  Prometheus only, the proxy's ConfigMap generated from deploy/haproxy/haproxy.cfg;
- HAProxy: the config's required directives, its documented environment variables,
  `haproxy -c` in both modes (static replicas, DNS), the health check's raw HTTP/2 bytes
  decoded, and a live run: a real rigless-server behind a real haproxy, the gRPC health
  check passing (L7OK), a call through the proxy, and the replica leaving the rotation
  while it drains (NOT_SERVING) although its port is still open;
- Prometheus: `promtool check rules`, `promtool check config`, and `promtool test rules`
  with synthetic series for the main alerts;
- yamllint over deploy/ when it is installed.

A missing tool (haproxy, promtool, yamllint, the built binaries) skips its test with a
message, and fails it under CI=true; a missing kubectl only skips (scripts/install-deps
installs Debian's kubernetes-client only where no other kubectl is installed). Standard library plus python3-yaml; Debian's /usr/bin/python3 and pytest.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path
from typing import Any, Iterator

import pytest
import yaml

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tests" / "testing"))
from pytest_support import REPO, build_dir, missing  # noqa: E402

DEPLOY = REPO / "deploy"
K8S = DEPLOY / "k8s"
HAPROXY_CFG = DEPLOY / "haproxy" / "haproxy.cfg"
PROMETHEUS = DEPLOY / "prometheus"
DASHBOARD = DEPLOY / "grafana" / "rigless-dashboard.json"
ADAPTER = K8S / "prometheus-adapter" / "rigless-adapter-config.yaml"
OVERLAYS = {"dev": "rigless-dev", "prod": "rigless"}
GRPC_PORT, METRICS_PORT = 50051, 9090
SERVER_UID = 10001  # the Dockerfile's USER
# Prometheus' own series, not exported by the server: allowed in expressions.
PROMETHEUS_SYNTHETIC = {"up"}


# ---------------------------------------------------------------------------------------
# Every file parses


def deploy_files(*suffixes: str) -> list[Path]:
    return sorted(p for p in DEPLOY.rglob("*") if p.is_file() and p.suffix in suffixes)


def load_yaml(path: Path) -> list[Any]:
    return [d for d in yaml.safe_load_all(path.read_text()) if d is not None]


@pytest.mark.parametrize("path", deploy_files(".yaml", ".yml"), ids=lambda p: str(p.relative_to(REPO)))
def test_yaml_parses(path: Path) -> None:
    documents = load_yaml(path)
    assert documents, f"{path} holds no document"
    for document in documents:
        assert isinstance(document, dict), f"{path}: a document is not a mapping"


@pytest.mark.parametrize("path", deploy_files(".json"), ids=lambda p: str(p.relative_to(REPO)))
def test_json_parses(path: Path) -> None:
    assert isinstance(json.loads(path.read_text()), dict)


def test_deploy_tree_has_what_the_docs_name() -> None:
    for relative in (
        "haproxy/haproxy.cfg", "haproxy/kustomization.yaml", "k8s/base/kustomization.yaml",
        "k8s/overlays/dev/kustomization.yaml", "k8s/overlays/prod/kustomization.yaml",
        "k8s/prometheus-adapter/rigless-adapter-config.yaml", "prometheus/prometheus.yml",
        "prometheus/alerts.yml", "grafana/rigless-dashboard.json",
    ):
        assert (DEPLOY / relative).is_file(), f"deploy/{relative} is missing"


def test_yamllint() -> None:
    if shutil.which("yamllint") is None:
        missing("yamllint is not installed (scripts/install-deps installs it)")
    config = (
        "{extends: default, rules: {line-length: {max: 150}, document-start: disable, "
        "truthy: {check-keys: false}, comments: {min-spaces-from-content: 1}, "
        "braces: {max-spaces-inside: 1}, brackets: {max-spaces-inside: 1}}}"
    )
    files = [str(p) for p in deploy_files(".yaml", ".yml")]
    result = subprocess.run(["yamllint", "-f", "parsable", "-d", config, *files], capture_output=True, text=True)
    assert result.returncode == 0, result.stdout + result.stderr


# ---------------------------------------------------------------------------------------
# The metrics the server exports


def documented_metrics() -> dict[str, str]:
    """{name: type} from docs/service.md's metrics table (shorthand `_misses_total` cells
    repeat the first name's prefix)."""
    text = (REPO / "docs" / "service.md").read_text()
    section = text.split("## Metrics", 1)[1].split("\n## ", 1)[0]
    metrics: dict[str, str] = {}
    for line in section.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) < 2 or not cells[0].startswith(("`rigless_", "`process_")):
            continue
        names = re.findall(r"`([a-z_:][a-z0-9_:]*)`", cells[0])
        first = names[0]
        kind = cells[1].split()[0]
        for name in names:
            if name.startswith("_"):
                segments = name.strip("_").split("_")
                name = "_".join(first.split("_")[: -len(segments)]) + name
            metrics[name] = kind
    return metrics


def code_metrics() -> dict[str, str]:
    """{name: type} from the registrations in server/service_metrics.cc."""
    text = (REPO / "server" / "service_metrics.cc").read_text()
    kinds = {"Counter": "counter", "CallbackCounter": "counter", "Gauge": "gauge",
             "CallbackGauge": "gauge", "Histogram": "histogram"}
    return {name: kinds[kind] for kind, name in
            re.findall(r'Add(\w+)\(\s*"((?:rigless|process)_[a-z0-9_]+)"', text)}


@pytest.fixture(scope="module")
def metrics() -> dict[str, str]:
    return documented_metrics()


@pytest.fixture(scope="module")
def series_names(metrics: dict[str, str]) -> set[str]:
    """Every series name the server's /metrics can contain."""
    names = set()
    for name, kind in metrics.items():
        if kind == "histogram":
            names.update(name + suffix for suffix in ("_bucket", "_sum", "_count"))
        else:
            names.add(name)
    return names


def test_documented_metrics_are_the_exported_ones(metrics: dict[str, str]) -> None:
    assert len(metrics) >= 10, f"could not read docs/service.md's metrics table: {metrics}"
    assert metrics == code_metrics(), "docs/service.md and server/service_metrics.cc disagree"


PROMQL_KEYWORDS = {
    "by", "without", "on", "ignoring", "group_left", "group_right", "and", "or", "unless",
    "bool", "offset", "inf", "nan",
}


def promql_metric_names(expr: str) -> set[str]:
    """The metric names an expression selects: identifiers that are neither functions,
    keywords, label names (inside {...} or by/without/on/ignoring/group_x lists) nor
    parts of strings, durations or Go template text."""
    text = re.sub(r"\{\{.*?\}\}", " ", expr)  # Go templates ({{ $labels.x }})
    text = re.sub(r"<<.*?>>", " ", text)  # prometheus-adapter templates
    text = re.sub(r'"(?:[^"\\]|\\.)*"|\'(?:[^\'\\]|\\.)*\'', '""', text)  # strings
    text = re.sub(r"\{[^{}]*\}", " ", text)  # label matchers
    text = re.sub(r"\[[^\]]*\]", " ", text)  # ranges and subqueries ([5m], [$__rate_interval])
    text = re.sub(r"\b(by|without|on|ignoring|group_left|group_right)\s*\([^)]*\)", " ", text)
    text = re.sub(r"\$\w+", " ", text)  # Grafana variables
    names = set()
    for match in re.finditer(r"(?<![\w.])([a-zA-Z_:][a-zA-Z0-9_:]*)", text):
        word = match.group(1)
        rest = text[match.end():].lstrip()
        if rest.startswith("(") or word.lower() in PROMQL_KEYWORDS:
            continue  # a function call or a keyword
        if re.fullmatch(r"\d+[smhdwy]", word):
            continue
        names.add(word)
    return names


def test_promql_metric_name_extraction() -> None:
    expr = (
        'histogram_quantile(0.99, sum by (namespace, le) (rate(rigless_stage_seconds_bucket'
        '{stage="encoder", pod=~"$pod"}[5m]))) > 0.25 and on (namespace) up{job="x"} == 0 '
        "unless sum without (le) (rigless_frames_in_flight offset 5m) / scalar(x_total)"
    )
    assert promql_metric_names(expr) == {"rigless_stage_seconds_bucket", "up", "rigless_frames_in_flight", "x_total"}


def check_expressions(where: str, expressions: list[str], series_names: set[str]) -> None:
    assert expressions, f"no expression found in {where}"
    allowed = series_names | PROMETHEUS_SYNTHETIC
    for expr in expressions:
        used = promql_metric_names(expr)
        assert used, f"{where}: no metric in {expr!r}"
        unknown = used - allowed
        assert not unknown, (
            f"{where}: {sorted(unknown)} are not metrics the server exports "
            f"(docs/service.md, server/service_metrics.cc): {expr}"
        )


def alert_rules() -> list[dict[str, Any]]:
    (document,) = load_yaml(PROMETHEUS / "alerts.yml")
    return [rule for group in document["groups"] for rule in group["rules"]]


def test_alerts_use_exported_metrics_only(series_names: set[str]) -> None:
    rules = alert_rules()
    check_expressions("alerts.yml", [r["expr"] for r in rules], series_names)
    for rule in rules:
        assert rule["alert"].startswith("Rigless"), rule["alert"]
        assert rule.get("labels", {}).get("severity") in ("warning", "critical"), rule["alert"]
        assert rule.get("annotations", {}).get("summary"), rule["alert"]


def test_alerts_cover_errors_latency_cache_and_saturation() -> None:
    used = set()
    for rule in alert_rules():
        used |= promql_metric_names(rule["expr"])
    for name in (
        "rigless_requests_total", "rigless_stage_seconds_bucket", "rigless_queue_seconds_bucket",
        "rigless_cache_hits_total", "rigless_cache_misses_total", "rigless_worker_queue_length",
        "rigless_frames_in_flight",
    ):
        assert name in used, f"no alert uses {name}"


def documented_stages() -> set[str]:
    """The values of rigless_stage_seconds' `stage` label, from docs/service.md's table."""
    text = (REPO / "docs" / "service.md").read_text()
    row = next(line for line in text.splitlines() if line.startswith("| `rigless_stage_seconds`"))
    labels = row.strip().strip("|").split("|")[2]
    listed = re.sub(r"\([^)]*\)", "", labels.split(":", 1)[1])
    return {s.strip() for s in listed.split(",") if s.strip()}


def test_stage_label_values_are_documented() -> None:
    stages = documented_stages()
    assert {"encoder", "decoder", "lbs", "codec"} <= stages, stages
    expressions = [r["expr"] for r in alert_rules()] + dashboard_expressions(json.loads(DASHBOARD.read_text()))
    for expr in expressions:
        for values in re.findall(r'stage\s*(?:=~|!~|=|!=)\s*"([^"]*)"', expr):
            unknown = set(values.split("|")) - stages
            assert not unknown, f"stages {sorted(unknown)} are not in docs/service.md ({sorted(stages)}): {expr}"


def dashboard_expressions(document: Any) -> list[str]:
    found = []
    if isinstance(document, dict):
        for key, value in document.items():
            if key == "expr" and isinstance(value, str):
                found.append(value)
            elif key == "query" and isinstance(value, str) and "label_values" in value:
                found.append(re.sub(r"label_values\((.*),\s*\w+\)$", r"\1", value))
            else:
                found.extend(dashboard_expressions(value))
    elif isinstance(document, list):
        for item in document:
            found.extend(dashboard_expressions(item))
    return found


def test_dashboard(series_names: set[str]) -> None:
    dashboard = json.loads(DASHBOARD.read_text())
    check_expressions("rigless-dashboard.json", dashboard_expressions(dashboard), series_names)
    panels = [p for p in dashboard["panels"] if p["type"] != "row"]
    titles = " | ".join(p["title"] for p in panels).lower()
    for topic in ("frames/s", "requests/s by code", "stage latency", "queue time", "in flight",
                  "cache hit ratio", "cache bytes", "bytes in / out"):
        assert topic in titles, f"the dashboard has no panel on {topic!r}: {titles}"
    assert len({p["id"] for p in dashboard["panels"]}) == len(dashboard["panels"]), "panel ids repeat"
    exprs = dashboard_expressions(dashboard)
    assert any("histogram_quantile" in e and "rigless_stage_seconds_bucket" in e for e in exprs)
    assert any("histogram_quantile" in e and "rigless_queue_seconds_bucket" in e for e in exprs)
    variables = {v["name"] for v in dashboard["templating"]["list"]}
    assert {"datasource", "namespace", "pod"} <= variables
    for panel in panels:
        for target in panel.get("targets", []):
            assert target["datasource"]["uid"] == "${datasource}", panel["title"]


# ---------------------------------------------------------------------------------------
# Kubernetes objects


def objects_from_files(paths: list[Path]) -> list[dict[str, Any]]:
    return [d for p in paths for d in load_yaml(p)]


def base_objects() -> list[dict[str, Any]]:
    (kustomization,) = load_yaml(K8S / "base" / "kustomization.yaml")
    return objects_from_files([K8S / "base" / name for name in kustomization["resources"]])


def find(objects: list[dict[str, Any]], kind: str, name: str) -> dict[str, Any]:
    found = [o for o in objects if o["kind"] == kind and o["metadata"]["name"] == name]
    assert len(found) == 1, f"expected one {kind}/{name}, found {len(found)}"
    return found[0]


def find_prefix(objects: list[dict[str, Any]], kind: str, prefix: str) -> dict[str, Any]:
    found = [o for o in objects if o["kind"] == kind and o["metadata"]["name"].startswith(prefix)]
    assert len(found) == 1, f"expected one {kind}/{prefix}*, found {len(found)}"
    return found[0]


def container(deployment: dict[str, Any], name: str) -> dict[str, Any]:
    containers = {c["name"]: c for c in deployment["spec"]["template"]["spec"]["containers"]}
    assert name in containers, f"{deployment['metadata']['name']} has no container {name}"
    return containers[name]


def env_of(c: dict[str, Any]) -> dict[str, Any]:
    return {e["name"]: e.get("value", e.get("valueFrom")) for e in c.get("env", [])}


def selects(selector: dict[str, str], labels: dict[str, str]) -> bool:
    return bool(selector) and all(labels.get(k) == v for k, v in selector.items())


def pod_labels(deployment: dict[str, Any]) -> dict[str, str]:
    return deployment["spec"]["template"]["metadata"]["labels"]


def quantity_mib(value: str) -> float:
    units = {"Ki": 1 / 1024, "Mi": 1, "Gi": 1024, "Ti": 1024 * 1024, "K": 1e3 / 2**20, "M": 1e6 / 2**20, "G": 1e9 / 2**20}
    match = re.fullmatch(r"([0-9.]+)([A-Za-z]*)", str(value))
    assert match, value
    return float(match.group(1)) * units.get(match.group(2), 1 / 2**20)


def quantity_cpu(value: Any) -> float:
    text = str(value)
    return float(text[:-1]) / 1000 if text.endswith("m") else float(text)


def server_flag_envs() -> set[str]:
    server = build_dir() / "server" / "rigless-server"
    if server.is_file():
        text = subprocess.run([str(server), "--help"], capture_output=True, text=True, check=True).stdout
        return set(re.findall(r"\(Env:(RIGLESS_[A-Z0-9_]+)\)", text))
    names = re.findall(r'"--([a-z0-9-]+)"', (REPO / "server" / "flags.cc").read_text())
    return {"RIGLESS_" + n.upper().replace("-", "_") for n in names}


def server_default(flag: str) -> str:
    """A flag's default: from `rigless-server --help` when it is built, else from the
    ServerOptions default server/server.h states in a comment ("Defaults 6 s and 30 s")."""
    server = build_dir() / "server" / "rigless-server"
    if server.is_file():
        text = subprocess.run([str(server), "--help"], capture_output=True, text=True, check=True).stdout
        m = re.search(rf"--{re.escape(flag)} [A-Z]+(?::[^=(]*)?(?:=(\S*))? \(Env:", text)
        assert m, f"rigless-server --help does not list --{flag}"
        return m.group(1) or ""
    fallback = {"drain-delay": "6"}
    return fallback[flag]


def prestop_sleep(c: dict[str, Any]) -> int:
    command = c["lifecycle"]["preStop"]["exec"]["command"]
    sleeps = [int(s) for s in re.findall(r"\bsleep (\d+)", " ".join(command))]
    assert sleeps, f"preStop does not sleep: {command}"
    return sum(sleeps)


def check_server(objects: list[dict[str, Any]]) -> None:
    deployment = find(objects, "Deployment", "rigless-server")
    spec = deployment["spec"]["template"]["spec"]
    server = container(deployment, "rigless-server")
    labels = pod_labels(deployment)
    assert selects(deployment["spec"]["selector"]["matchLabels"], labels)
    # probes: native gRPC on the API port
    for probe in ("readinessProbe", "livenessProbe", "startupProbe"):
        assert server[probe].get("grpc", {}).get("port") == GRPC_PORT, f"{probe} is not grpc on {GRPC_PORT}"
    ports = {p["name"]: p["containerPort"] for p in server["ports"]}
    assert ports == {"grpc": GRPC_PORT, "metrics": METRICS_PORT}, ports
    # environment: only real flags, and the values the rest depends on
    env = env_of(server)
    unknown = {n for n in env if n.startswith("RIGLESS_")} - server_flag_envs()
    assert not unknown, f"not rigless-server variables (rigless-server --help): {sorted(unknown)}"
    assert env["RIGLESS_REPLICA"] == {"fieldRef": {"fieldPath": "metadata.name"}}
    grace = int(env["RIGLESS_GRACE"])
    drain_delay = float(env.get("RIGLESS_DRAIN_DELAY", server_default("drain-delay")))
    sleep = prestop_sleep(server)
    period = spec["terminationGracePeriodSeconds"]
    assert period > sleep + drain_delay + grace, (
        f"terminationGracePeriodSeconds {period} must exceed preStop {sleep} s + "
        f"RIGLESS_DRAIN_DELAY {drain_delay} s + RIGLESS_GRACE {grace} s"
    )
    # resources: threads = what the CPU limit gives, caches inside the memory limit
    limits, requests = server["resources"]["limits"], server["resources"]["requests"]
    threads = int(env["RIGLESS_THREADS"])
    assert 0 < threads <= quantity_cpu(limits["cpu"]), f"RIGLESS_THREADS {threads} vs CPU limit {limits['cpu']}"
    assert quantity_cpu(requests["cpu"]) <= quantity_cpu(limits["cpu"])
    caches = int(env["RIGLESS_CACHE_PREPARED_MIB"]) + int(env["RIGLESS_CACHE_UPLOAD_MIB"])
    assert quantity_mib(limits["memory"]) >= caches + 256, (
        f"memory limit {limits['memory']} leaves under 256 MiB beside the caches ({caches} MiB)"
    )
    assert quantity_mib(requests["memory"]) <= quantity_mib(limits["memory"])
    security = spec["securityContext"]
    assert security["runAsNonRoot"] is True and security["runAsUser"] == SERVER_UID
    # the headless Service for the proxies and Prometheus
    headless = find(objects, "Service", "rigless-server-headless")
    assert headless["spec"]["clusterIP"] == "None"
    assert selects(headless["spec"]["selector"], labels)
    assert {p["port"] for p in headless["spec"]["ports"]} == {GRPC_PORT, METRICS_PORT}
    # PodDisruptionBudget
    pdb = find(objects, "PodDisruptionBudget", "rigless-server")
    assert pdb["apiVersion"] == "policy/v1"
    assert selects(pdb["spec"]["selector"]["matchLabels"], labels)
    assert "maxUnavailable" in pdb["spec"] or "minAvailable" in pdb["spec"]


def check_hpa(objects: list[dict[str, Any]], metrics: dict[str, str]) -> None:
    hpa = find(objects, "HorizontalPodAutoscaler", "rigless-server")
    deployment = find(objects, "Deployment", "rigless-server")
    assert hpa["apiVersion"] == "autoscaling/v2"
    target = hpa["spec"]["scaleTargetRef"]
    assert (target["kind"], target["name"]) == ("Deployment", deployment["metadata"]["name"])
    (metric,) = hpa["spec"]["metrics"]
    assert metric["type"] == "Pods"
    name = metric["pods"]["metric"]["name"]
    assert name == "rigless_frames_in_flight"
    assert metrics.get(name) == "gauge", f"the HPA metric {name} is not a gauge in docs/service.md"
    assert metric["pods"]["target"]["type"] == "AverageValue"
    average = quantity_cpu(metric["pods"]["target"]["averageValue"])
    threads = int(env_of(container(deployment, "rigless-server"))["RIGLESS_THREADS"])
    assert 0 < average < threads + 1e-9, f"HPA target {average} frames/pod should be under the {threads} threads"
    assert 1 <= hpa["spec"]["minReplicas"] <= deployment["spec"]["replicas"] <= hpa["spec"]["maxReplicas"]


def check_proxy(objects: list[dict[str, Any]], rendered: bool) -> None:
    deployment = find(objects, "Deployment", "rigless-proxy")
    haproxy = container(deployment, "haproxy")
    labels = pod_labels(deployment)
    assert selects(deployment["spec"]["selector"]["matchLabels"], labels)
    service = find(objects, "Service", "rigless")
    assert selects(service["spec"]["selector"], labels)
    assert {p["port"] for p in service["spec"]["ports"]} >= {GRPC_PORT}
    # the environment: only variables haproxy.cfg documents, DNS mode on the headless Service
    env = env_of(haproxy)
    documented = haproxy_documented_variables()
    unknown = {n for n in env if n.startswith("RIGLESS_")} - documented
    assert not unknown, f"variables haproxy.cfg does not document: {sorted(unknown)}"
    assert env["RIGLESS_PROXY_DNS_NAME"].startswith("rigless-server-headless.$(POD_NAMESPACE).svc.")
    assert "POD_NAMESPACE" in env
    assert env["RIGLESS_PROXY_LISTEN"].endswith(f":{GRPC_PORT}")
    # the configuration: the generated ConfigMap, mounted where the command reads it
    volumes = {v["name"]: v for v in deployment["spec"]["template"]["spec"]["volumes"]}
    config_map = volumes["config"]["configMap"]["name"]
    mount = next(m for m in haproxy["volumeMounts"] if m["name"] == "config")
    assert " ".join(haproxy["command"] + haproxy["args"]).endswith(f"-f {mount['mountPath']}/haproxy.cfg")
    if rendered:
        generated = find_prefix(objects, "ConfigMap", "rigless-haproxy-")
        assert config_map == generated["metadata"]["name"], "the proxy does not mount the generated ConfigMap"
        assert generated["data"]["haproxy.cfg"] == HAPROXY_CFG.read_text(), "ConfigMap differs from haproxy.cfg"
    else:
        assert config_map == "rigless-haproxy"
    # graceful stop within the grace period: preStop, then up to hard-stop-after
    hard_stop = int(re.search(r"hard-stop-after (\d+)s", HAPROXY_CFG.read_text()).group(1))
    period = deployment["spec"]["template"]["spec"]["terminationGracePeriodSeconds"]
    sleeps = re.findall(r"sleep (\d+)", " ".join(haproxy["lifecycle"]["preStop"]["exec"]["command"]))
    assert "kill -USR1 1" in " ".join(haproxy["lifecycle"]["preStop"]["exec"]["command"])
    assert period > int(sleeps[0]) + hard_stop, f"proxy grace {period} <= preStop + hard-stop-after {hard_stop}"
    pdb = find(objects, "PodDisruptionBudget", "rigless-proxy")
    assert selects(pdb["spec"]["selector"]["matchLabels"], labels)


def rule_ports(rule: dict[str, Any]) -> set[int]:
    return {p["port"] for p in rule.get("ports", [])}


def check_network_policies(objects: list[dict[str, Any]]) -> None:
    server_labels = pod_labels(find(objects, "Deployment", "rigless-server"))
    proxy_labels = pod_labels(find(objects, "Deployment", "rigless-proxy"))
    policy = find(objects, "NetworkPolicy", "rigless-server")
    assert selects(policy["spec"]["podSelector"]["matchLabels"], server_labels)
    assert policy["spec"]["policyTypes"] == ["Ingress"]
    opened: set[int] = set()
    for rule in policy["spec"]["ingress"]:
        ports = rule_ports(rule)
        assert ports, f"an ingress rule opens every port: {rule}"
        assert rule.get("from"), f"an ingress rule admits everyone to {ports}"
        opened |= ports
        for peer in rule["from"]:
            if GRPC_PORT in ports:
                assert set(peer) == {"podSelector"}, f"{GRPC_PORT} must be open to the proxy pods only: {peer}"
                assert selects(peer["podSelector"]["matchLabels"], proxy_labels), peer
            if METRICS_PORT in ports:
                assert set(peer) == {"namespaceSelector", "podSelector"}, f"{METRICS_PORT}: Prometheus only: {peer}"
                assert peer["podSelector"]["matchLabels"].get("app.kubernetes.io/name") == "prometheus", peer
        assert not (GRPC_PORT in ports and METRICS_PORT in ports), "API and metrics need different peers"
    assert opened == {GRPC_PORT, METRICS_PORT}, opened
    proxy_policy = find(objects, "NetworkPolicy", "rigless-proxy")
    assert selects(proxy_policy["spec"]["podSelector"]["matchLabels"], proxy_labels)
    for rule in proxy_policy["spec"]["ingress"]:
        if 8404 in rule_ports(rule):
            assert rule.get("from"), "the proxy's stats port must not be open to everyone"


def test_base_objects(metrics: dict[str, str]) -> None:
    objects = base_objects()
    check_server(objects)
    check_hpa(objects, metrics)
    check_proxy(objects, rendered=False)
    check_network_policies(objects)


def test_overlays_patch_known_objects() -> None:
    base = {(o["kind"], o["metadata"]["name"]) for o in base_objects()}
    for overlay in OVERLAYS:
        folder = K8S / "overlays" / overlay
        (kustomization,) = load_yaml(folder / "kustomization.yaml")
        assert kustomization["bases"] == ["../../base"]
        assert kustomization["namespace"] == OVERLAYS[overlay]
        for patch in kustomization.get("patchesStrategicMerge", []):
            for document in load_yaml(folder / patch):
                key = (document["kind"], document["metadata"]["name"])
                assert key in base, f"{overlay}/{patch} patches {key}, which the base does not have"


def test_prometheus_adapter_serves_the_hpa_metric(series_names: set[str]) -> None:
    (config_map,) = load_yaml(ADAPTER)
    assert config_map["kind"] == "ConfigMap"
    config = yaml.safe_load(config_map["data"]["config.yaml"])
    hpa = find(base_objects(), "HorizontalPodAutoscaler", "rigless-server")
    wanted = hpa["spec"]["metrics"][0]["pods"]["metric"]["name"]
    served = {}
    for rule in config["rules"]:
        check_expressions("prometheus-adapter seriesQuery", [rule["seriesQuery"]], series_names)
        check_expressions("prometheus-adapter metricsQuery", [rule["metricsQuery"].replace("<<.Series>>", "x_series")],
                          series_names | {"x_series"})
        (series,) = promql_metric_names(rule["seriesQuery"])
        name = rule["name"]
        exposed = re.sub(name["matches"], name.get("as", "$0").replace("${1}", r"\1"), series)
        served[exposed] = rule
    assert wanted in served, f"no prometheus-adapter rule serves {wanted}: {sorted(served)}"
    overrides = served[wanted]["resources"]["overrides"]
    assert overrides == {"namespace": {"resource": "namespace"}, "pod": {"resource": "pod"}}


def test_prometheus_scrape_config_labels_namespace_and_pod() -> None:
    (config,) = load_yaml(PROMETHEUS / "prometheus.yml")
    jobs = {j["job_name"]: j for j in config["scrape_configs"]}
    job = jobs["rigless"]
    assert job["kubernetes_sd_configs"] == [{"role": "pod"}]
    targets = {r.get("target_label"): r["source_labels"] for r in job["relabel_configs"] if r.get("target_label")}
    assert targets["namespace"] == ["__meta_kubernetes_namespace"]
    assert targets["pod"] == ["__meta_kubernetes_pod_name"]
    keeps = [r for r in job["relabel_configs"] if r.get("action") == "keep"]
    deployment = find(base_objects(), "Deployment", "rigless-server")
    labels = pod_labels(deployment)
    ports = {p["name"] for p in container(deployment, "rigless-server")["ports"]}
    for keep in keeps:
        values = []
        for source in keep["source_labels"]:
            if source == "__meta_kubernetes_pod_container_port_name":
                values.append("metrics" if "metrics" in ports else "")
            else:
                label = source.removeprefix("__meta_kubernetes_pod_label_")
                values.append(next((v for k, v in labels.items() if re.sub(r"[^a-zA-Z0-9_]", "_", k) == label), ""))
        assert re.fullmatch(keep["regex"], ";".join(values)), f"the server pods fail the keep rule {keep}"
    assert jobs["rigless-local"]["static_configs"], "no static example job"
    for static in jobs["rigless-local"]["static_configs"]:
        assert {"namespace", "pod"} <= set(static["labels"])
    assert config["rule_files"] == ["alerts.yml"]


# ---------------------------------------------------------------------------------------
# kubectl kustomize


def kubectl() -> str | None:
    path = os.environ.get("KUBECTL") or shutil.which("kubectl")
    if not path:
        return None
    try:
        probe = subprocess.run([path, "kustomize", "--help"], capture_output=True, text=True, timeout=30)
    except (OSError, subprocess.TimeoutExpired):
        return None
    return path if probe.returncode == 0 else None


@pytest.fixture(scope="module")
def rendered() -> dict[str, list[dict[str, Any]]]:
    tool = kubectl()
    if tool is None:
        pytest.skip("no working kubectl (kubectl kustomize renders offline; Debian 12: kubernetes-client, "
                    "or KUBECTL=/path/to/kubectl)")
    out = {}
    for overlay in OVERLAYS:
        result = subprocess.run([tool, "kustomize", str(K8S / "overlays" / overlay)],
                                capture_output=True, text=True, timeout=120)
        assert result.returncode == 0, f"kubectl kustomize {overlay}: {result.stderr}"
        out[overlay] = [d for d in yaml.safe_load_all(result.stdout) if d is not None]
    return out


@pytest.mark.parametrize("overlay", sorted(OVERLAYS))
def test_rendered_overlay(rendered: dict[str, list[dict[str, Any]]], overlay: str, metrics: dict[str, str]) -> None:
    objects = rendered[overlay]
    namespace = OVERLAYS[overlay]
    kinds = sorted(o["kind"] for o in objects)
    assert kinds == sorted([
        "ConfigMap", "Deployment", "Deployment", "HorizontalPodAutoscaler", "Namespace",
        "NetworkPolicy", "NetworkPolicy", "PodDisruptionBudget", "PodDisruptionBudget",
        "Service", "Service",
    ]), kinds
    for o in objects:
        if o["kind"] == "Namespace":
            assert o["metadata"]["name"] == namespace
        else:
            assert o["metadata"].get("namespace") == namespace, f"{o['kind']}/{o['metadata']['name']}"
    check_server(objects)
    check_hpa(objects, metrics)
    check_proxy(objects, rendered=True)
    check_network_policies(objects)
    server = container(find(objects, "Deployment", "rigless-server"), "rigless-server")
    assert server["image"] != "rigless", "the overlay does not set the server image"


def test_prod_is_bigger_than_dev(rendered: dict[str, list[dict[str, Any]]]) -> None:
    def size(overlay: str) -> tuple[int, float, int]:
        objects = rendered[overlay]
        deployment = find(objects, "Deployment", "rigless-server")
        cpu = quantity_cpu(container(deployment, "rigless-server")["resources"]["limits"]["cpu"])
        return deployment["spec"]["replicas"], cpu, find(objects, "HorizontalPodAutoscaler", "rigless-server")["spec"]["maxReplicas"]

    dev, prod = size("dev"), size("prod")
    assert all(p > d for p, d in zip(prod, dev)), f"prod {prod} vs dev {dev} (replicas, CPUs, max replicas)"


# ---------------------------------------------------------------------------------------
# HAProxy


def haproxy_documented_variables() -> set[str]:
    header = HAPROXY_CFG.read_text().split("\nglobal", 1)[0]
    names = set(re.findall(r"\b(RIGLESS_PROXY_[A-Z0-9_]+)\b", header))
    for prefix, first, last in re.findall(r"(RIGLESS_PROXY_[A-Z_]+_)(\d+) … RIGLESS_PROXY_[A-Z_]+_(\d+)", header):
        names.update(f"{prefix}{i}" for i in range(int(first), int(last) + 1))
    return names


def test_haproxy_config_directives() -> None:
    text = HAPROXY_CFG.read_text()
    config = "\n".join(line.split("#", 1)[0].rstrip() for line in text.splitlines())
    assert re.search(r"^\s*bind \S+ proto h2\s*$", config, re.MULTILINE), "the gRPC front end must bind with proto h2"
    for directive in (
        r"balance hdr\(x-rigless-target\)", r"hash-type consistent", r"hash-balance-factor 400",
        r"timeout tunnel \S+", r"timeout client \S+", r"timeout server \S+", r"stats socket \S+ .*level admin",
        r"default-server proto h2 check", r"option tcp-check", r"http-request use-service prometheus-exporter",
        r"stats uri /stats", r"monitor-uri /healthz",
    ):
        assert re.search(directive, config), f"haproxy.cfg lacks {directive!r}"
    used = set(re.findall(r"\$\{(RIGLESS_PROXY_[A-Z0-9_]+)", config)) | set(re.findall(r"defined\((RIGLESS_PROXY_[A-Z0-9_]+)\)", config))
    undocumented = used - haproxy_documented_variables()
    assert not undocumented, f"haproxy.cfg uses variables its header does not document: {sorted(undocumented)}"
    for server in re.findall(r"^\s*server (\S+) ", config, re.MULTILINE):
        assert re.fullmatch(r"replica\d", server), server


def test_haproxy_header_comment_states_its_load_bound() -> None:
    """The file's header says how far above the average a replica may go: the factor it
    names must be hash-balance-factor's (it said 1.5x while the setting was 400, i.e. 4x)."""
    text = HAPROXY_CFG.read_text()
    header = text.split("\nglobal", 1)[0]
    stated = re.search(r"more than ([0-9.]+)x the average", " ".join(header.replace("#", " ").split()))
    assert stated, "haproxy.cfg's header no longer states the load bound ('more than Nx the average')"
    factor = re.search(r"^\s*hash-balance-factor\s+(\d+)", text, re.MULTILINE)
    assert factor, "haproxy.cfg has no hash-balance-factor"
    assert float(stated.group(1)) == int(factor.group(1)) / 100, (
        f"the header says {stated.group(1)}x, hash-balance-factor {factor.group(1)} means "
        f"{int(factor.group(1)) / 100:g}x")


def haproxy_seconds(value: str) -> float:
    m = re.fullmatch(r"(\d+(?:\.\d+)?)(ms|s|m)?", value)
    assert m, value
    return float(m.group(1)) * {"ms": 0.001, "s": 1, "m": 60, None: 0.001}[m.group(2)]


def test_drain_delay_outlasts_the_proxy_health_checks() -> None:
    """A replica must keep accepting calls until HAProxy has stopped sending them: its
    default --drain-delay must exceed the longest time the shipped checks take to mark it
    DOWN, fall × (inter + timeout check) (a NOT_SERVING answer fails by timing out)."""
    text = HAPROXY_CFG.read_text()
    inter = re.search(r'RIGLESS_PROXY_CHECK_INTER-([0-9a-z.]+)\}', text).group(1)
    fall = int(re.search(r"^\s*default-server .*\bfall (\d+)", text, re.MULTILINE).group(1))
    timeout_check = re.search(r"^\s*timeout check (\S+)", text, re.MULTILINE).group(1)
    worst = fall * (haproxy_seconds(inter) + haproxy_seconds(timeout_check))
    delay = float(server_default("drain-delay"))
    assert delay > worst, (f"--drain-delay {delay} s does not outlast HAProxy's worst detection "
                           f"time {worst} s (fall {fall} x (inter {inter} + timeout check {timeout_check}))")


def hpack_literal(block: bytes, offset: int) -> tuple[str | int, str, int]:
    """One HPACK "literal without indexing" field (no Huffman): (name or static index, value, next offset)."""
    first = block[offset]
    assert first & 0xF0 == 0, f"not a literal-without-indexing field: {first:#x}"
    index, offset = first & 0x0F, offset + 1
    if index == 0x0F:
        index, offset = 15 + block[offset], offset + 1
    if index == 0:
        length = block[offset]
        name: str | int = block[offset + 1 : offset + 1 + length].decode()
        offset += 1 + length
    else:
        name = index
    length = block[offset]
    assert length < 0x80, "Huffman or long value"
    return name, block[offset + 1 : offset + 1 + length].decode(), offset + 1 + length


def h2_frames(data: bytes) -> list[tuple[int, int, int, bytes]]:
    frames = []
    while data:
        length = int.from_bytes(data[:3], "big")
        frames.append((data[3], data[4], int.from_bytes(data[5:9], "big") & 0x7FFFFFFF, data[9 : 9 + length]))
        data = data[9 + length :]
    return frames


def test_haproxy_health_check_bytes_are_a_grpc_health_check() -> None:
    """Decodes the check's hex: an HTTP/2 connection with one grpc.health.v1.Health/Check
    call, and the expected answer: a DATA frame holding HealthCheckResponse{SERVING}."""
    text = HAPROXY_CFG.read_text()
    sent = bytes.fromhex("".join(re.findall(r"tcp-check send-binary ([0-9a-f]+)", text)))
    preface = b"PRI * HTTP/2.0\r\n\r\nSM\r\n\r\n"
    assert sent.startswith(preface)
    frames = h2_frames(sent[len(preface):])
    assert [(t, f, s) for t, f, s, _ in frames] == [(4, 0, 0), (1, 4, 1), (0, 1, 1)], frames  # SETTINGS, HEADERS, DATA
    block = frames[1][3]
    assert block[:2] == bytes([0x83, 0x86]), "expected :method POST, :scheme http (static table)"
    fields, offset = {}, 2
    while offset < len(block):
        name, value, offset = hpack_literal(block, offset)
        fields[name] = value
    static = {1: ":authority", 4: ":path", 31: "content-type"}
    headers = {static.get(k, k): v for k, v in fields.items()}
    assert headers == {":path": "/grpc.health.v1.Health/Check", ":authority": "rigless",
                       "content-type": "application/grpc", "te": "trailers"}, headers
    assert frames[2][3] == bytes(5), "the request must be one empty gRPC message"
    (expected,) = re.findall(r"tcp-check expect binary ([0-9a-f]+)", text)
    (frame,) = h2_frames(bytes.fromhex(expected))
    assert frame[:3] == (0, 0, 1), "expected a DATA frame on stream 1"
    assert frame[3] == bytes([0, 0, 0, 0, 2, 0x08, 0x01]), "expected HealthCheckResponse{status: SERVING}"


def haproxy_binary() -> str:
    path = shutil.which("haproxy") or ("/usr/sbin/haproxy" if Path("/usr/sbin/haproxy").is_file() else None)
    if path is None:
        missing("haproxy is not installed (scripts/install-deps installs it)")
    return path


def haproxy_check(env: dict[str, str]) -> subprocess.CompletedProcess[str]:
    clean = {k: v for k, v in os.environ.items() if not k.startswith("RIGLESS_PROXY_")}
    return subprocess.run([haproxy_binary(), "-c", "-f", str(HAPROXY_CFG)], env={**clean, **env},
                          capture_output=True, text=True, timeout=60)


@pytest.mark.parametrize("mode", ["static", "dns"])
def test_haproxy_config_is_valid(mode: str, tmp_path: Path) -> None:
    env = {"RIGLESS_PROXY_SOCKET": str(tmp_path / "admin.sock")}
    if mode == "static":
        env.update({f"RIGLESS_PROXY_SERVER_{i}": f"127.0.0.1:{50060 + i}" for i in range(1, 9)})
    else:
        env["RIGLESS_PROXY_DNS_NAME"] = "rigless-server-headless.rigless.svc.cluster.local"
    result = haproxy_check(env)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "Configuration file is valid" in result.stdout + result.stderr


def test_haproxy_config_refuses_no_replicas(tmp_path: Path) -> None:
    result = haproxy_check({"RIGLESS_PROXY_SOCKET": str(tmp_path / "admin.sock")})
    assert result.returncode != 0
    assert "RIGLESS_PROXY_SERVER_1" in result.stderr


# ---------------------------------------------------------------------------------------
# A real rigless-server behind a real haproxy


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_for(predicate, timeout: float, what: str, interval: float = 0.1):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(interval)
    pytest.fail(f"timed out after {timeout} s waiting for {what}")


def haproxy_server_state(admin_socket: Path, server: str) -> tuple[str, str] | None:
    """(status, check_status) of a server from the runtime API's `show stat`."""
    try:
        with socket.socket(socket.AF_UNIX) as s:
            s.settimeout(2)
            s.connect(str(admin_socket))
            s.sendall(b"show stat\n")
            data = b""
            while chunk := s.recv(65536):
                data += chunk
    except OSError:
        return None
    lines = data.decode().splitlines()
    if not lines or not lines[0].startswith("# "):
        return None
    header = lines[0][2:].split(",")
    for line in lines[1:]:
        row = dict(zip(header, line.split(",")))
        if row.get("pxname") == "rigless_replicas" and row.get("svname") == server:
            return row["status"], row["check_status"]
    return None


def hold_open_call(port: int) -> socket.socket:
    """Opens an UploadMesh call over raw HTTP/2 and sends nothing more: a call in flight that
    keeps the server draining (up to --grace) after SIGTERM."""
    def literal(index: int, value: str) -> bytes:
        return bytes([index, len(value)]) + value.encode()

    def frame(kind: int, flags: int, stream: int, payload: bytes) -> bytes:
        return len(payload).to_bytes(3, "big") + bytes([kind, flags]) + stream.to_bytes(4, "big") + payload

    block = (bytes([0x83, 0x86]) + literal(4, "/rigless.v1.Retarget/UploadMesh") + literal(1, "rigless")
             + bytes([0x0F, 0x10, 16]) + b"application/grpc" + bytes([0, 2]) + b"te" + bytes([8]) + b"trailers")
    s = socket.create_connection(("127.0.0.1", port))
    s.sendall(b"PRI * HTTP/2.0\r\n\r\nSM\r\n\r\n" + frame(4, 0, 0, b"") + frame(4, 1, 0, b"") + frame(1, 4, 1, block))
    return s


@pytest.fixture
def server_and_proxy(tmp_path: Path) -> Iterator[dict[str, Any]]:
    haproxy = haproxy_binary()
    server = build_dir() / "server" / "rigless-server"
    cli = build_dir() / "tools" / "rigless" / "rigless"
    model = REPO / "models" / "tiny" / "model.safetensors"
    for path in (server, cli, model):
        if not path.is_file():
            missing(f"{path} not found (build: cmake --build --preset release --target rigless-server rigless)")
    server_log = tmp_path / "server.log"
    server_env = {k: v for k, v in os.environ.items() if not k.startswith("RIGLESS_")}
    with server_log.open("w") as log:
        server_process = subprocess.Popen(
            [str(server), "--listen", "127.0.0.1:0", "--metrics-listen", "", "--model", str(model),
             "--threads", "1", "--grace", "20", "--replica", "deploy-test"],
            stderr=log, stdout=subprocess.DEVNULL, env=server_env)
    processes = [server_process]
    try:
        def serving_port() -> int | None:
            assert server_process.poll() is None, f"rigless-server exited: {server_log.read_text()}"
            match = re.search(r'"event":"serving","port":(\d+)', server_log.read_text())
            return int(match.group(1)) if match else None

        port = wait_for(serving_port, 60, "rigless-server to serve")
        admin = tmp_path / "admin.sock"
        listen = free_port()
        env = {k: v for k, v in os.environ.items() if not k.startswith("RIGLESS_PROXY_")}
        env.update({
            "RIGLESS_PROXY_SERVER_1": f"127.0.0.1:{port}",
            "RIGLESS_PROXY_LISTEN": f"127.0.0.1:{listen}",
            "RIGLESS_PROXY_STATS": f"127.0.0.1:{free_port()}",
            "RIGLESS_PROXY_SOCKET": str(admin),
            "RIGLESS_PROXY_CHECK_INTER": "300ms",
        })
        proxy_log = (tmp_path / "haproxy.log").open("w")
        proxy = subprocess.Popen([haproxy, "-W", "-db", "-f", str(HAPROXY_CFG)], env=env,
                                 stdout=proxy_log, stderr=subprocess.STDOUT)
        processes.append(proxy)
        yield {"server": server_process, "server_port": port, "proxy_port": listen, "admin": admin,
               "cli": cli, "log": tmp_path / "haproxy.log", "server_log": server_log}
    finally:
        for process in reversed(processes):
            if process.poll() is None:
                process.send_signal(signal.SIGTERM)
        for process in reversed(processes):
            try:
                process.wait(timeout=30)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()


def test_proxy_routes_grpc_and_drops_a_draining_replica(server_and_proxy: dict[str, Any]) -> None:
    ctx = server_and_proxy
    admin, log = ctx["admin"], ctx["log"]
    state = wait_for(lambda: (s := haproxy_server_state(admin, "replica1")) and s[1] == "L7OK" and s,
                     20, f"haproxy's gRPC health check to pass ({log.read_text() if log.exists() else ''})")
    assert state[0] == "UP", state
    # a gRPC call through the proxy
    health = subprocess.run([str(ctx["cli"]), "health", "--server", f"127.0.0.1:{ctx['proxy_port']}"],
                            capture_output=True, text=True, timeout=30)
    assert health.returncode == 0, health.stdout + health.stderr
    # drain: with a call in flight the server keeps its port open for --grace seconds but
    # answers NOT_SERVING; the check must take it out of the rotation meanwhile
    held = hold_open_call(ctx["server_port"])
    try:
        time.sleep(0.3)
        ctx["server"].send_signal(signal.SIGTERM)
        wait_for(lambda: "draining" in ctx["server_log"].read_text(), 10, "the server to start draining")
        state = wait_for(lambda: (s := haproxy_server_state(admin, "replica1")) and s[0].startswith("DOWN") and s,
                         10, "haproxy to mark the draining replica DOWN")
        assert ctx["server"].poll() is None, "the server exited: the drain was not held open"
        with socket.create_connection(("127.0.0.1", ctx["server_port"]), timeout=2):
            pass  # the port still accepts: a TCP check would have kept the replica UP
        assert state[1] == "L7TOUT", f"expected the gRPC check to fail on NOT_SERVING, got {state}"
    finally:
        held.close()
    assert ctx["server"].wait(timeout=30) == 0


# ---------------------------------------------------------------------------------------
# Prometheus


def promtool() -> str:
    path = shutil.which("promtool")
    if path is None:
        missing("promtool is not installed (Debian: the prometheus package; scripts/install-deps installs it)")
    return path


def test_promtool_check_rules() -> None:
    result = subprocess.run([promtool(), "check", "rules", str(PROMETHEUS / "alerts.yml")],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stdout + result.stderr
    assert f"SUCCESS: {len(alert_rules())} rules found" in result.stdout


def test_promtool_check_config(tmp_path: Path) -> None:
    """promtool check config (which also checks alerts.yml). Debian's Prometheus is built
    without Kubernetes service discovery; if this promtool rejects kubernetes_sd_configs, the
    check runs again with those replaced by static targets, so that everything else (the
    relabelling included) is still validated."""
    tool = promtool()
    result = subprocess.run([tool, "check", "config", str(PROMETHEUS / "prometheus.yml")],
                            capture_output=True, text=True, timeout=60)
    output = result.stdout + result.stderr
    if result.returncode != 0 and "field kubernetes_sd_configs not found" in output:
        (config,) = load_yaml(PROMETHEUS / "prometheus.yml")
        for job in config["scrape_configs"]:
            if job.pop("kubernetes_sd_configs", None) is not None:
                job["static_configs"] = [{"targets": ["127.0.0.1:9"]}]
        (tmp_path / "prometheus.yml").write_text(yaml.safe_dump(config))
        shutil.copy(PROMETHEUS / "alerts.yml", tmp_path / "alerts.yml")
        result = subprocess.run([tool, "check", "config", str(tmp_path / "prometheus.yml")],
                                capture_output=True, text=True, timeout=60)
        output = result.stdout + result.stderr
    assert result.returncode == 0, output
    assert "SUCCESS" in output


PROMTOOL_TESTS = """
rule_files: [{alerts}]
evaluation_interval: 1m
tests:
  # 5 % of calls INTERNAL for 20 minutes: the error-rate alert fires, the rejection one not.
  - interval: 1m
    input_series:
      - series: 'rigless_requests_total{{namespace="prod", pod="a", method="StreamTransfer", code="OK"}}'
        values: '0+95x30'
      - series: 'rigless_requests_total{{namespace="prod", pod="a", method="StreamTransfer", code="INTERNAL"}}'
        values: '0+5x30'
    alert_rule_test:
      - eval_time: 25m
        alertname: RiglessHighErrorRate
        exp_alerts:
          - exp_labels: {{severity: critical, namespace: prod}}
      - eval_time: 25m
        alertname: RiglessRequestsRejected
        exp_alerts: []
  # half the cache lookups miss for an hour: the hit-ratio alert fires.
  - interval: 1m
    input_series:
      - series: 'rigless_cache_hits_total{{namespace="prod", pod="a"}}'
        values: '0+60x70'
      - series: 'rigless_cache_misses_total{{namespace="prod", pod="a"}}'
        values: '0+60x70'
    alert_rule_test:
      - eval_time: 60m
        alertname: RiglessCacheHitRatioLow
        exp_alerts:
          - exp_labels: {{severity: warning, namespace: prod}}
  # every wait for a worker takes about 0.4 s: the queue-time alert fires.
  - interval: 1m
    input_series:
      - series: 'rigless_queue_seconds_bucket{{namespace="prod", pod="a", le="0.25"}}'
        values: '0x30'
      - series: 'rigless_queue_seconds_bucket{{namespace="prod", pod="a", le="0.5"}}'
        values: '0+10x30'
      - series: 'rigless_queue_seconds_bucket{{namespace="prod", pod="a", le="+Inf"}}'
        values: '0+10x30'
    alert_rule_test:
      - eval_time: 25m
        alertname: RiglessQueueTimeHigh
        exp_alerts:
          - exp_labels: {{severity: warning, namespace: prod}}
"""


def test_promtool_alert_unit_tests(tmp_path: Path) -> None:
    """promtool test rules on synthetic series: the alerts fire when they should. They run on
    a copy without annotations (promtool would compare their rendered text too)."""
    (document,) = load_yaml(PROMETHEUS / "alerts.yml")
    for group in document["groups"]:
        for rule in group["rules"]:
            rule.pop("annotations", None)
    alerts = tmp_path / "alerts.yml"
    alerts.write_text(yaml.safe_dump(document))
    tests = tmp_path / "alerts_test.yml"
    tests.write_text(PROMTOOL_TESTS.format(alerts=json.dumps(str(alerts))))
    result = subprocess.run([promtool(), "test", "rules", str(tests)], capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stdout + result.stderr


# ---------------------------------------------------------------------------------------
# CI installs the tools these tests need


def test_install_deps_installs_the_deployment_tools() -> None:
    text = (REPO / "scripts" / "install-deps").read_text()
    packages = text.split("PACKAGES=(", 1)[1].split("\n)", 1)[0]
    section = packages.split("# deployment checks", 1)
    assert len(section) == 2, "scripts/install-deps has no '# deployment checks' group"
    words = re.sub(r"#[^\n]*", " ", section[1]).split()
    for package in ("haproxy", "prometheus"):
        assert package in words, f"scripts/install-deps does not install {package}"
