"""Static checks of the Dockerfile (CI has no Docker engine, so the image is never built here).

- the build stage (FROM debian:12) runs scripts/install-deps and the CMake release preset,
  building the targets rigless-server and rigless, and copies every source folder the
  top-level CMakeLists.txt needs;
- the runtime stage (FROM debian:12-slim) installs exactly scripts/runtime-packages and no
  other package, runs as uid 10001, exposes 50051 and 9090, has the gRPC HEALTHCHECK, the
  ENTRYPOINT with the listen/metrics/model flags (real rigless-server flags, and the model
  path is where the model is copied to) and STOPSIGNAL SIGTERM;
- scripts/runtime-packages equals what the built binaries link against: ldd of
  rigless-server and rigless, every resolved library mapped to its Debian package with
  dpkg -S, minus the packages debian:12-slim already has (BASE_IMAGE_PACKAGES). A new link
  dependency therefore fails CI until it is added to the list. Without the built binaries
  (RIGLESS_BUILD_DIR, default build/release) that test skips, and fails under CI=true.

Runs with Debian's /usr/bin/python3 and pytest; standard library only.
"""

from __future__ import annotations

import json
import os
import re
import shlex
import shutil
import subprocess
from dataclasses import dataclass, field
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
CI = os.environ.get("CI") == "true"
DOCKERFILE = REPO / "Dockerfile"
RUNTIME_PACKAGES = REPO / "scripts" / "runtime-packages"
MODEL_IN_IMAGE = "/usr/share/rigless/models/default/model.safetensors"
BINARIES = ("server/rigless-server", "tools/rigless/rigless")

# The packages of the debian:12-slim (bookworm-slim) image, from its published package
# manifest (docker-library/repo-info, repos/debian/local/bookworm-slim.md). A library of
# one of these needs no line in scripts/runtime-packages; today that is libc6, libstdc++6,
# libgcc-s1 (the C and C++ runtime) and zlib1g.
BASE_IMAGE_PACKAGES = frozenset(
    """
    adduser apt base-files base-passwd bash bsdutils coreutils dash debconf
    debian-archive-keyring debianutils diffutils dpkg e2fsprogs findutils gcc-12-base gpgv
    grep gzip hostname init-system-helpers libacl1 libapt-pkg6.0 libattr1 libaudit-common
    libaudit1 libblkid1 libbz2-1.0 libc-bin libc6 libcap-ng0 libcap2 libcom-err2 libcrypt1
    libdb5.3 libdebconfclient0 libext2fs2 libffi8 libgcc-s1 libgcrypt20 libgmp10
    libgnutls30 libgpg-error0 libhogweed6 libidn2-0 liblz4-1 liblzma5 libmd0 libmount1
    libnettle8 libp11-kit0 libpam-modules libpam-modules-bin libpam-runtime libpam0g
    libpcre2-8-0 libseccomp2 libselinux1 libsemanage-common libsemanage2 libsepol2
    libsmartcols1 libss2 libstdc++6 libsystemd0 libtasn1-6 libtinfo6 libudev1 libunistring2
    libuuid1 libxxhash0 libzstd1 login logsave mawk mount ncurses-base ncurses-bin passwd
    perl-base sed sysvinit-utils tar tzdata usr-is-merged util-linux util-linux-extra
    zlib1g
    """.split()
)


def missing(message: str) -> None:
    """Skips the calling test; under CI=true (where everything is built first) fails it."""
    if CI:
        pytest.fail(f"{message} (CI=true: the build must have run before these tests)")
    pytest.skip(message)


# ---------------------------------------------------------------------------------------
# A small Dockerfile reader: instructions with continuation lines joined, grouped by stage.


@dataclass
class Instruction:
    keyword: str  # upper case: FROM, RUN, COPY, ...
    args: str  # the rest of the instruction, continuation lines joined with spaces
    line: int

    def exec_form(self) -> list[str] | None:
        """The JSON array of an exec-form instruction (CMD ["a", "b"]), or None."""
        text = self.args
        if self.keyword == "HEALTHCHECK":
            text = text[text.index("CMD") + 3 :] if "CMD" in text else ""
        text = text.strip()
        if not text.startswith("["):
            return None
        value = json.loads(text)
        assert isinstance(value, list) and all(isinstance(v, str) for v in value), self
        return value


@dataclass
class Stage:
    image: str
    name: str
    instructions: list[Instruction] = field(default_factory=list)

    def all(self, keyword: str) -> list[Instruction]:
        return [i for i in self.instructions if i.keyword == keyword]

    def one(self, keyword: str) -> Instruction:
        found = self.all(keyword)
        assert len(found) == 1, f"stage {self.name}: expected one {keyword}, found {len(found)}"
        return found[0]


def read_dockerfile(path: Path = DOCKERFILE) -> list[Stage]:
    instructions: list[Instruction] = []
    pending, start = "", 0
    for number, raw in enumerate(path.read_text().splitlines(), start=1):
        stripped = raw.strip()
        if stripped.startswith("#") or (not stripped and not pending):
            continue  # comments (also inside continuations, as Docker does) and blank lines
        if not pending:
            start = number
        if stripped.endswith("\\"):
            pending += stripped[:-1] + " "
            continue
        text = pending + stripped
        pending = ""
        keyword, _, args = text.partition(" ")
        instructions.append(Instruction(keyword.upper(), " ".join(args.split()), start))
    assert not pending, "Dockerfile ends inside a continuation line"
    stages: list[Stage] = []
    for instruction in instructions:
        if instruction.keyword == "FROM":
            words = instruction.args.split()
            name = words[2] if len(words) == 3 and words[1].upper() == "AS" else str(len(stages))
            stages.append(Stage(words[0], name))
        else:
            assert stages, f"line {instruction.line}: {instruction.keyword} before FROM"
            stages[-1].instructions.append(instruction)
    return stages


def read_runtime_packages(path: Path = RUNTIME_PACKAGES) -> list[str]:
    """The package names, as `grep -v '^#'` plus word splitting in the Dockerfile sees them."""
    packages = []
    for number, line in enumerate(path.read_text().splitlines(), start=1):
        if line.startswith("#"):
            continue
        words = line.split()
        assert len(words) <= 1, (
            f"scripts/runtime-packages:{number}: one package per line, comments on their own "
            f"line (the Dockerfile installs $(grep -v '^#' ...)): {line!r}"
        )
        assert not line.lstrip().startswith("#"), (
            f"scripts/runtime-packages:{number}: a comment must start the line: {line!r}"
        )
        packages.extend(words)
    return packages


@pytest.fixture(scope="module")
def stages() -> list[Stage]:
    return read_dockerfile()


@pytest.fixture(scope="module")
def build(stages: list[Stage]) -> Stage:
    return stages[0]


@pytest.fixture(scope="module")
def runtime(stages: list[Stage]) -> Stage:
    return stages[-1]


def run_commands(stage: Stage) -> str:
    return " && ".join(i.args for i in stage.all("RUN"))


# ---------------------------------------------------------------------------------------
# The build stage


def test_two_stages_on_debian_12(stages: list[Stage]) -> None:
    assert [s.image for s in stages] == ["debian:12", "debian:12-slim"]
    assert stages[0].name == "build"


def test_build_stage_runs_install_deps_and_the_release_preset(build: Stage) -> None:
    commands = run_commands(build)
    assert re.search(r"(^|&& |; )scripts/install-deps( |$)", commands), commands
    assert re.search(r"cmake --preset release( |$)", commands), commands
    match = re.search(r"cmake --build --preset release ((?:--target \S+ ?|\S+ ?)+)", commands)
    assert match, f"no `cmake --build --preset release --target ...` in: {commands}"
    targets = set(match.group(1).replace("--target", " ").split())
    assert {"rigless-server", "rigless"} <= targets, targets
    # install-deps is copied and run before the sources arrive, so its layer is cached.
    copies = [i for i in build.instructions if i.keyword in ("COPY", "RUN")]
    first_run = next(n for n, i in enumerate(copies) if i.keyword == "RUN")
    assert "scripts/install-deps" in copies[first_run].args
    assert all("scripts/install-deps" in i.args for i in copies[:first_run]), copies[:first_run]


def copied_sources(stage: Stage) -> set[str]:
    sources: set[str] = set()
    for copy in stage.all("COPY"):
        words = [w for w in copy.args.split() if not w.startswith("--")]
        sources.update(w.rstrip("/") for w in words[:-1])
    return sources


def test_build_stage_copies_what_the_cmake_project_needs(build: Stage) -> None:
    """Every folder the top-level CMakeLists.txt adds or includes is copied into the stage
    (the Dockerfile lists the sources one by one so that build*/ of a work tree, with its
    CMakeCache.txt from another path, never lands in the image)."""
    sources = copied_sources(build)
    top = (REPO / "CMakeLists.txt").read_text()
    needed = {"CMakeLists.txt", "CMakePresets.json"}
    needed.update(re.findall(r"add_subdirectory\(\s*([\w./-]+)", top))
    needed.update(Path(p).parts[0] for p in re.findall(r"include\(\s*(cmake/[\w./-]+)", top))
    needed.update(re.findall(r"EXISTS \$\{CMAKE_SOURCE_DIR\}/([\w/-]+)/CMakeLists.txt", top))
    # python/ stays out of the image on purpose: the top-level CMakeLists.txt adds it only
    # where its sources are (the build stage builds the server and the CLI).
    needed.discard("python")
    for path in sorted(needed):
        covered = any(path == s or path.startswith(s + "/") for s in sources)
        assert covered, f"the build stage does not COPY {path} (copied: {sorted(sources)})"
        assert (REPO / path).exists(), f"{path} named in CMakeLists.txt does not exist"


# ---------------------------------------------------------------------------------------
# The runtime stage


def test_runtime_stage_installs_exactly_the_runtime_package_list(runtime: Stage) -> None:
    copies = {
        words[-1]: words[0]
        for words in ([w for w in c.args.split() if not w.startswith("--")] for c in runtime.all("COPY"))
        if words[0] == "scripts/runtime-packages"
    }
    assert copies, "the runtime stage does not COPY scripts/runtime-packages"
    (in_image,) = copies
    installs = [c for c in re.split(r"&&|;", run_commands(runtime)) if "apt-get install" in c or "apt install" in c]
    assert len(installs) == 1, f"expected one apt-get install in the runtime stage: {installs}"
    words = installs[0].split()
    assert "--no-install-recommends" in words and "-y" in words, installs[0]
    after = installs[0].split("apt-get install", 1)[1]
    rest = after.split()
    while rest and rest[0].startswith("-"):
        rest.pop(0)  # apt-get options (-y, --no-install-recommends)
    # exactly the list, through the one substitution, and no package named inline
    assert " ".join(rest) == f"$(grep -v '^#' {in_image})", (
        f"the runtime stage must install `$(grep -v '^#' {in_image})` and nothing else: {after}"
    )
    assert "/var/lib/apt/lists" in run_commands(runtime), "apt lists are not cleaned up"


def test_runtime_package_list_is_well_formed() -> None:
    packages = read_runtime_packages()
    assert packages, "scripts/runtime-packages lists no package"
    assert len(packages) == len(set(packages)), "duplicates in scripts/runtime-packages"
    for name in packages:
        assert re.fullmatch(r"[a-z0-9][a-z0-9+.-]+", name), f"not a Debian package name: {name}"
    assert not set(packages) & BASE_IMAGE_PACKAGES, (
        "already in debian:12-slim, drop from scripts/runtime-packages: "
        f"{sorted(set(packages) & BASE_IMAGE_PACKAGES)}"
    )


def test_runtime_stage_user_ports_health_entrypoint(runtime: Stage) -> None:
    assert runtime.one("USER").args.split(":")[0] == "10001"
    assert "--uid 10001" in run_commands(runtime), "no user with uid 10001 is created"
    assert sorted(runtime.one("EXPOSE").args.split()) == ["50051", "9090"]
    assert runtime.one("HEALTHCHECK").exec_form() == ["rigless", "health", "--server", "127.0.0.1:50051"]
    assert runtime.one("STOPSIGNAL").args == "SIGTERM"
    entrypoint = runtime.one("ENTRYPOINT").exec_form()
    assert entrypoint is not None, "ENTRYPOINT must be the exec form (signals reach the server)"
    assert entrypoint[0] == "rigless-server"
    flags = dict(zip(entrypoint[1::2], entrypoint[2::2]))
    assert len(entrypoint) % 2 == 1, entrypoint
    assert flags == {
        "--listen": "0.0.0.0:50051",
        "--metrics-listen": "0.0.0.0:9090",
        "--model": MODEL_IN_IMAGE,
    }


def test_runtime_stage_copies_the_binaries_and_the_model(runtime: Stage) -> None:
    destinations = {}
    for copy in runtime.all("COPY"):
        words = copy.args.split()
        destinations[words[-1]] = words
    for binary in ("rigless-server", "rigless"):
        path = f"/usr/bin/{binary}"
        assert path in destinations, f"{binary} is not copied to {path}"
        words = destinations[path]
        assert "--from=build" in words, words
        assert any(w.startswith("/src/build/release/") and w.endswith("/" + binary) for w in words), words
    assert MODEL_IN_IMAGE in destinations, "the model is not copied where --model points"
    assert "models/default/model.safetensors" in destinations[MODEL_IN_IMAGE]
    assert (REPO / "models/default/model.safetensors").is_file()


def test_entrypoint_flags_are_rigless_server_flags(runtime: Stage) -> None:
    """The flags the image passes exist (from `rigless-server --help` when built, else from
    server/flags.cc), so a renamed flag cannot silently break the image."""
    entrypoint = runtime.one("ENTRYPOINT").exec_form() or []
    used = {w[2:] for w in entrypoint if w.startswith("--")}
    server = build_dir() / "server" / "rigless-server"
    if server.is_file():
        text = subprocess.run([str(server), "--help"], capture_output=True, text=True, check=True).stdout
        known = set(re.findall(r"^\s+--([a-z0-9-]+)[ =]", text, re.MULTILINE))
    else:
        known = set(re.findall(r'"--([a-z0-9-]+)"', (REPO / "server/flags.cc").read_text()))
    assert known, "could not list rigless-server's flags"
    assert used <= known, f"unknown rigless-server flags in ENTRYPOINT: {sorted(used - known)}"


# ---------------------------------------------------------------------------------------
# The runtime package list against the binaries' link dependencies


def build_dir() -> Path:
    path = Path(os.environ.get("RIGLESS_BUILD_DIR", "build/release"))
    return path if path.is_absolute() else REPO / path


def ldd_libraries(binaries: list[Path]) -> dict[str, str]:
    """{library path as ldd resolved it: soname}, over all binaries."""
    out = subprocess.run(["ldd", *map(str, binaries)], capture_output=True, text=True, check=True).stdout
    libraries: dict[str, str] = {}
    not_found = []
    for line in out.splitlines():
        line = line.strip()
        if line.endswith(":") or not line:
            continue  # "build/release/...: " header of each binary
        if "=> not found" in line:
            not_found.append(line.split()[0])
            continue
        match = re.match(r"(\S+) => (/\S+) \(0x", line) or re.match(r"((/\S+)) \(0x", line)
        if match:  # linux-vdso.so.1 has no file and no package
            libraries[match.group(2)] = match.group(1)
    assert not not_found, f"ldd: libraries not found: {not_found}"
    return libraries


def usrmerge_variants(path: str) -> list[str]:
    """The names dpkg may have recorded a library under: as given, resolved, with and
    without the /usr prefix (Debian 12 is /usr-merged; packages still ship some libraries
    under /lib)."""
    candidates = [path, os.path.realpath(path)]
    for p in list(candidates):
        candidates.append(p[4:] if p.startswith("/usr/") else "/usr" + p)
    return list(dict.fromkeys(candidates))


def packages_of(paths: list[str]) -> dict[str, str]:
    """{library path: Debian package} through dpkg -S (one call for all candidate names)."""
    candidates = {p: usrmerge_variants(p) for p in paths}
    everything = sorted({c for names in candidates.values() for c in names})
    result = subprocess.run(["dpkg", "-S", *everything], capture_output=True, text=True)
    owners: dict[str, str] = {}
    for line in result.stdout.splitlines():
        match = re.match(r"^([^\s:,]+)(?::[a-z0-9-]+)?: (/.+)$", line)
        if match:  # skips "diversion by ..." and multi-package directory lines
            owners[match.group(2)] = match.group(1)
    mapping = {}
    unowned = []
    for path, names in candidates.items():
        package = next((owners[n] for n in names if n in owners), None)
        if package is None:
            unowned.append(path)
        else:
            mapping[path] = package
    assert not unowned, (
        f"libraries that no Debian package owns (built by hand? the image cannot get them "
        f"from apt): {unowned}"
    )
    return mapping


def test_runtime_packages_match_the_binaries_link_dependencies() -> None:
    binaries = [build_dir() / b for b in BINARIES]
    absent = [str(b) for b in binaries if not b.is_file()]
    if absent:
        missing(f"built binaries not found: {', '.join(absent)} (build them: cmake --preset release "
                f"&& cmake --build --preset release --target rigless-server rigless)")
    for tool in ("ldd", "dpkg"):
        if shutil.which(tool) is None:
            missing(f"{tool} is not installed")
    libraries = ldd_libraries(binaries)
    by_package: dict[str, list[str]] = {}
    for path, package in packages_of(sorted(libraries)).items():
        by_package.setdefault(package, []).append(libraries[path])
    needed = {p for p in by_package if p not in BASE_IMAGE_PACKAGES}
    listed = set(read_runtime_packages())
    report = "\n".join(f"  {p}: {', '.join(sorted(by_package[p]))}" for p in sorted(needed - listed))
    assert not needed - listed, (
        "the binaries link libraries of packages missing from scripts/runtime-packages "
        f"(add them there; the Dockerfile installs that list):\n{report}"
    )
    assert not listed - needed, (
        "scripts/runtime-packages lists packages the binaries do not link against "
        f"(remove them, or they are in debian:12-slim already): {sorted(listed - needed)}"
    )
    # the C/C++ runtime the binaries need does come from the base image
    assert {"libc6", "libstdc++6", "libgcc-s1"} <= set(by_package), sorted(by_package)


def test_shell_words_of_the_install_match_the_list() -> None:
    """What the Dockerfile's `$(grep -v '^#' ...)` expands to, run here with the real grep."""
    if shutil.which("grep") is None or shutil.which("sh") is None:
        pytest.skip("no grep/sh")
    expanded = subprocess.run(
        ["sh", "-c", f"printf '%s\\n' $(grep -v '^#' {shlex.quote(str(RUNTIME_PACKAGES))})"],
        capture_output=True, text=True, check=True,
    ).stdout.split()
    assert expanded == read_runtime_packages()
