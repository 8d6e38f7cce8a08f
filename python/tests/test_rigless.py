"""The rigless Python package against a real `rigless serve` on shared assets.

What a pipeline relies on: the binding gives the CLI's results (same meshes, same uploads,
same codec), frames can be an array or an iterator and results come while the stream runs,
errors carry the server's ErrorDetail as attributes, Cancel stops a stream, the GIL is free
during network calls, foreign Draco bytes are refused, and the skinned representation plays
back the stream.
"""

from __future__ import annotations

import ast
import inspect
import re
import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path
from types import ModuleType
from typing import Any, Iterator

import numpy as np
import pytest

from conftest import MAX_FRAMES_PER_STREAM, REPO, build_dir, missing


def read_obj_vertices(path: Path) -> np.ndarray:
    rows = [line.split()[1:4] for line in path.read_text().splitlines() if line.startswith("v ")]
    return np.asarray(rows, dtype=np.float32)


# ---------------------------------------------------------------------------------------
# Results


def test_retarget_gives_the_cli_result(
    rigless: ModuleType, client: Any, server: Any, cli: Path, shared: Path, source: Any,
    target: Any, tmp_path: Path
) -> None:
    """The same clip through `rigless retarget --out DIR/` and through the binding."""
    out = tmp_path / "frames"
    command = [
        str(cli), "retarget", "--server", server.address,
        "--source", str(shared / "zeroad-units/biped_clip_library.glb"), "--clip", "walk_relax_m",
        "--frames", "8", "--target", target.path, "--out", f"{out}/",
    ]
    result = subprocess.run(command, capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    expected = np.stack([read_obj_vertices(p) for p in sorted(out.glob("frame_*.obj"))])

    frames = client.retarget(source, source.frames, target)

    assert frames.shape == (8, target.mesh.num_vertices, 3) and frames.dtype == np.float32
    # The OBJ files hold 9 significant digits: the difference is the print rounding.
    assert np.abs(frames - expected).max() <= 1e-6 * target.height
    # And the motion is there: the frames differ from the rest pose and from each other.
    assert np.abs(frames[4] - target.vertices).max() > 0.01 * target.height
    assert np.abs(frames[4] - frames[0]).max() > 0.01 * target.height


def test_load_motion_samples_like_the_cli(rigless: ModuleType, shared: Path, tmp_path: Path) -> None:
    path = shared / "zeroad-units/biped_clip_library.glb"
    character = rigless.load_character(path)
    motion = rigless.load_motion(path, "walk_relax_m", frames=5)
    clip = character.clip("walk_relax_m")
    assert len(motion) == 5 and motion.clip == "walk_relax_m"
    assert motion.fps == pytest.approx(4 / clip.duration)
    np.testing.assert_array_equal(motion.frames[-1], character.pose("walk_relax_m", clip.start + clip.duration))
    assert motion.rest.id == character.mesh.id
    # --fps alone: duration·fps + 1 frames.
    assert len(rigless.load_motion(path, "walk_relax_m", fps=10)) == int(clip.duration * 10) + 1

    bvh = rigless.load_motion(shared / "mocap-bvh/01_01.bvh", frames=3)
    assert bvh.frames.shape == (3, bvh.rest.num_vertices, 3)
    assert "body of" in bvh.description

    folder = tmp_path / "posed"
    folder.mkdir()
    for f in range(3):
        lines = [f"v {x:.9g} {y:.9g} {z:.9g}" for x, y, z in motion.frames[f]]
        lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in motion.rest.faces]
        (folder / f"frame_{f}.obj").write_text("\n".join(lines) + "\n")
    from_folder = rigless.load_motion(folder)
    np.testing.assert_allclose(from_folder.frames, motion.frames[:3], atol=1e-6)


def test_stream_hands_frames_over_while_it_runs(client: Any, source: Any, target: Any) -> None:
    """An iterator source is pulled as the stream needs it, and results come in order."""
    count = 60
    frames = np.concatenate([source.frames] * 8)[:count]
    pulled = []

    def generate() -> Iterator[np.ndarray]:
        for index, frame in enumerate(frames):
            pulled.append(index)
            yield frame

    pulled_at_first_result = None
    indices = []
    results = []
    with client.stream(source, generate(), target, frame_count=count, buffer=2) as stream:
        for index, vertices in stream:
            if pulled_at_first_result is None:
                pulled_at_first_result = len(pulled)
            indices.append(index)
            results.append(vertices)
        assert stream.done and stream.stats["frames"] == count
    assert indices == list(range(count))
    # The window (4 frames in flight) and the buffer (2) bound what was read ahead.
    assert pulled_at_first_result is not None and pulled_at_first_result <= 12
    np.testing.assert_array_equal(np.stack(results), client.retarget(source, frames, target))


def test_frames_as_a_list_or_a_generator_without_length(client: Any, source: Any, target: Any) -> None:
    expected = client.retarget(source, source.frames, target)
    np.testing.assert_array_equal(client.retarget(source, list(source.frames), target), expected)
    np.testing.assert_array_equal(client.retarget(source, (f for f in source.frames), target), expected)
    done = []
    client.retarget(source, source.frames, target, progress=lambda d, t: done.append((d, t)))
    assert done == [(d, 8) for d in range(1, 9)]


def test_transfer_one_pose(client: Any, source: Any, target: Any) -> None:
    pose = client.transfer(source, source.frames[3], target)
    assert pose.shape == (target.mesh.num_vertices, 3)
    # A stream's first frame is a key frame: the same as a single transfer of it.
    np.testing.assert_allclose(pose, client.retarget(source, source.frames[3:4], target)[0], atol=2e-4 * target.height)


def test_part_transforms_on_the_wire_pose_like_the_vertices(rigless: ModuleType, client: Any, source: Any, target: Any) -> None:
    by_vertices = client.retarget(source, source.frames, target)
    by_transforms = client.retarget(source, source.frames, target, wire="part-transforms")
    # Each within 1e-4 of the height of the server's result (the default error bound).
    np.testing.assert_allclose(by_transforms, by_vertices, atol=2e-4 * target.height, rtol=0)
    assert np.abs(by_transforms - target.mesh.vertices).max() > 0.01 * target.height
    streamed = [v for _, v in client.stream(source, source.frames, target, wire="part-transforms")]
    np.testing.assert_array_equal(np.stack(streamed), by_transforms)
    with pytest.raises(rigless.InvalidArgumentError, match="wire must be"):
        client.retarget(source, source.frames, target, wire="bones")


# ---------------------------------------------------------------------------------------
# Errors


def test_server_errors_carry_the_error_detail(rigless: ModuleType, client: Any, source: Any, target: Any) -> None:
    with pytest.raises(rigless.InvalidArgumentError) as refused:
        client.retarget(source, source.frames, target, refine_iterations=51)
    assert refused.value.reason == "INVALID_REQUEST"
    assert refused.value.field == "options.refine_iterations"
    assert refused.value.code == "INVALID_ARGUMENT" and refused.value.server_detail
    assert isinstance(refused.value, ValueError)

    bad = source.frames.copy()
    bad[3, 5, 1] = 1e31
    with pytest.raises(rigless.InvalidArgumentError) as frame:
        client.retarget(source, bad, target)
    assert (frame.value.reason, frame.value.frame) == ("INVALID_FRAME", 3)
    assert "vertex 5" in str(frame.value) and "max_abs_coordinate" in str(frame.value)

    too_many = np.repeat(source.frames[:1], MAX_FRAMES_PER_STREAM + 1, axis=0)
    with pytest.raises(rigless.ResourceExhaustedError) as limit:
        client.retarget(source, too_many, target)
    assert (limit.value.reason, limit.value.limit) == ("LIMIT_EXCEEDED", MAX_FRAMES_PER_STREAM)


def test_errors_the_binding_finds_name_field_frame_and_mesh(
    rigless: ModuleType, client: Any, source: Any, target: Any
) -> None:
    with pytest.raises(rigless.InvalidArgumentError) as shape:
        client.retarget(source, source.frames[:, :-1], target)
    assert shape.value.field == "frames" and shape.value.mesh == source.rest.name
    assert f"{source.rest.num_vertices} vertices" in str(shape.value)

    def short_at_five() -> Iterator[np.ndarray]:
        for index, frame in enumerate(source.frames):
            yield frame[:-1] if index == 5 else frame

    with pytest.raises(rigless.InvalidArgumentError) as iterated:
        client.retarget(source, short_at_five(), target, frame_count=8)
    assert (iterated.value.field, iterated.value.frame) == ("frames", 5)

    class Broken(Exception):
        pass

    def raising() -> Iterator[np.ndarray]:
        yield source.frames[0]
        raise Broken("the capture device went away")

    with pytest.raises(Broken, match="capture device"):
        client.retarget(source, raising(), target, frame_count=8)

    with pytest.raises(rigless.InvalidArgumentError) as ended:
        client.retarget(source, iter(source.frames[:3]), target, frame_count=8)
    assert ended.value.frame == 3 and "ended after 3 frames" in str(ended.value)

    with pytest.raises(rigless.InvalidArgumentError, match="faces must hold integers"):
        rigless.Mesh(target.vertices, target.faces.astype(np.float32))
    nan = np.array(target.vertices)
    nan[7, 2] = np.nan
    with pytest.raises(rigless.InvalidArgumentError, match="vertex 7"):
        rigless.Mesh(nan, target.faces, "nan.obj")
    with pytest.raises(rigless.NotFoundError, match="no clip 'nope'; its clips: 'build'"):
        rigless.load_motion(source.character.path, "nope")
    with pytest.raises(FileNotFoundError):
        rigless.load_character("/nonexistent/walk.glb")


def test_unreachable_server_is_a_connection_error(rigless: ModuleType, source: Any, target: Any) -> None:
    client = rigless.Client("127.0.0.1:1", max_attempts=2, backoff=0.01, max_backoff=0.02)
    start = time.monotonic()
    with pytest.raises(rigless.UnavailableError) as health:
        client.health(timeout=2)
    assert isinstance(health.value, ConnectionError) and health.value.code == "UNAVAILABLE"
    with pytest.raises(rigless.UnavailableError, match="uploading meshes"):
        client.retarget(source, source.frames, target)
    assert time.monotonic() - start < 10


def test_no_address_is_explained(rigless: ModuleType, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("RIGLESS_SERVER", raising=False)
    with pytest.raises(rigless.InvalidArgumentError, match="RIGLESS_SERVER") as error:
        rigless.Client()
    assert error.value.field == "address"
    with pytest.raises(rigless.InvalidArgumentError, match="window"):
        rigless.Client("127.0.0.1:1", window=0)


# ---------------------------------------------------------------------------------------
# Cancel and the GIL


def test_cancel_stops_a_stream_and_the_server_carries_on(
    rigless: ModuleType, client: Any, server: Any, source: Any, target: Any
) -> None:
    def streams_done() -> list[str]:
        return [line for line in server.log_text().splitlines() if '"event":"stream_done"' in line]

    before = len(streams_done())
    frames = np.repeat(source.frames, 30, axis=0)[:240]
    stream = client.stream(source, frames, target, buffer=2)
    index, _ = next(stream)
    assert index == 0
    stream.cancel()
    assert stream.cancelled and not stream.running
    with pytest.raises(rigless.CancelledError, match="cancelled after 1 of 240 frames"):
        next(stream)
    with pytest.raises(rigless.CancelledError):
        stream.poll()
    stream.close()
    # The server noticed: the stream ended CANCELLED, not after 240 frames.
    deadline = time.monotonic() + 10
    while len(streams_done()) == before and time.monotonic() < deadline:
        time.sleep(0.05)
    done = streams_done()[before:]
    assert len(done) == 1 and '"CANCELLED"' in done[0], done
    np.testing.assert_array_equal(
        client.retarget(source, source.frames[:2], target), client.retarget(source, source.frames[:2], target)
    )


def test_leaving_the_loop_early_stops_the_stream(client: Any, source: Any, target: Any) -> None:
    frames = np.repeat(source.frames, 30, axis=0)[:240]
    for index, _ in client.stream(source, frames, target, buffer=2):
        if index == 2:
            break
    assert client.retarget(source, source.frames[:1], target).shape[0] == 1


def test_network_calls_release_the_gil(client: Any, source: Any, target: Any) -> None:
    """Another Python thread runs while a retarget is in flight (Blender's UI stays live)."""
    # Four streams of 300 frames (the test server's limit per stream): well beyond the 0.1 s
    # this needs to tell (one stream of 200 frames took as little as 0.095 s here).
    frames = np.repeat(source.frames, 40, axis=0)[:300]

    def work() -> None:
        for _ in range(4):
            client.retarget(source, frames, target)
        finished.set()

    finished = threading.Event()
    thread = threading.Thread(target=work, daemon=True)
    ticks, longest, last = 0, 0.0, time.monotonic()
    start = last
    thread.start()
    while not finished.is_set() and time.monotonic() - start < 60:
        time.sleep(0.001)
        now = time.monotonic()
        longest, last, ticks = max(longest, now - last), now, ticks + 1
    thread.join(timeout=60)
    elapsed = time.monotonic() - start
    assert finished.is_set()
    assert elapsed > 0.1, "the retarget was too quick to tell"
    assert longest < 0.1 and ticks > 50, (ticks, longest, elapsed)
    print(f"4 retargets of 300 frames: {elapsed:.2f} s, {ticks} ticks of this thread, longest gap {longest * 1e3:.1f} ms")


def test_poll_for_event_loops(client: Any, source: Any, target: Any) -> None:
    stream = client.stream(source, source.frames, target)
    got: list[int] = []
    deadline = time.monotonic() + 30
    while not stream.done and time.monotonic() < deadline:
        got += [index for index, _ in stream.poll(max_frames=3)]
        time.sleep(0.005)
    got += [index for index, _ in stream.poll()]
    assert got == list(range(8)) and stream.done


# ---------------------------------------------------------------------------------------
# Meshes and uploads


def test_meshes_are_named_by_content_and_uploaded_once(rigless: ModuleType, client: Any, target: Any) -> None:
    again = rigless.Mesh(target.vertices, target.faces, "again")
    assert again.id == target.mesh.id and len(again.id) == 64
    assert not again.vertices.flags.writeable
    assert np.abs(again.decoded_vertices - again.vertices).max() <= again.height / 2**14
    moved = np.array(target.vertices)
    moved[0, 0] += 0.01
    fresh = rigless.Mesh(moved, target.faces, "moved")
    assert fresh.id != again.id
    assert client.upload(fresh) == 1
    assert client.upload(fresh, again) == 0


def test_foreign_draco_bytes_are_refused(rigless: ModuleType, target: Any, tmp_path: Path) -> None:
    mesh = target.mesh
    # Bytes this library encoded are recognised.
    assert rigless.Mesh.from_draco(mesh.draco, "again").id == mesh.id
    # A rigless encoding at other settings is not taken for one at 14 bits.
    twelve = rigless.Mesh(target.vertices, target.faces, draco_bits=12)
    with pytest.raises(rigless.InvalidArgumentError, match="not encoded by rigless") as error:
        rigless.Mesh.from_draco(twelve.draco, "twelve")
    assert error.value.field == "data"
    assert rigless.Mesh.from_draco(twelve.draco, draco_bits=12).id == twelve.id
    # Another vertex order, checked against the caller's vertices.
    order = np.random.default_rng(1).permutation(mesh.num_vertices)
    inverse = np.argsort(order)
    shuffled = rigless.Mesh(target.vertices[order], inverse[target.faces])
    with pytest.raises(rigless.InvalidArgumentError, match="reordered"):
        rigless.Mesh.from_draco(shuffled.draco, vertices=target.vertices)
    assert rigless.Mesh.from_draco(shuffled.draco, trust_vertex_order=True).id == shuffled.id

    # Debian's draco_encoder (the case): reorders vertices even at -cl 0.
    encoder = shutil.which("draco_encoder")
    if encoder is None:
        missing("draco_encoder not installed (apt-get install draco; scripts/test installs it)")
    obj = tmp_path / "target.obj"
    lines = [f"v {x:.9g} {y:.9g} {z:.9g}" for x, y, z in target.vertices]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in target.faces]
    obj.write_text("\n".join(lines) + "\n")
    drc = tmp_path / "target.drc"
    subprocess.run([encoder, "-i", obj, "-o", drc, "-cl", "0", "-qp", "14"], check=True, capture_output=True)
    with pytest.raises(rigless.InvalidArgumentError, match="not encoded by rigless"):
        rigless.Mesh.from_draco(drc.read_bytes(), "target.drc")
    with pytest.raises(rigless.InvalidArgumentError, match="reordered or moved"):
        rigless.Mesh.from_draco(drc.read_bytes(), "target.drc", vertices=target.vertices)


# ---------------------------------------------------------------------------------------
# Skinning and the skinned representation


def test_skinning_and_the_skinned_representation(
    rigless: ModuleType, client: Any, source: Any, target: Any, tmp_path: Path
) -> None:
    skinning = client.skinning(target)
    weights, parts = skinning
    assert weights.shape == parts.shape == (target.mesh.num_vertices, skinning.top_k)
    np.testing.assert_allclose(weights.sum(axis=1), 1, atol=1e-5)
    assert parts.min() >= 0 and parts.max() < skinning.num_parts == client.model_info().num_parts
    np.testing.assert_array_equal(skinning.dominant_part, parts[:, 0])

    frames = client.retarget(source, source.frames, target)
    skin = rigless.fit_skin(target, skinning, frames, fps=source.fps)
    assert skin.num_frames == 8 and skin.influences == 8
    assert skin.joint_names == [f"part_{k}" for k in skin.joint_parts]
    assert skin.rotations.shape == (8, skin.num_joints, 4)
    np.testing.assert_allclose(np.linalg.norm(skin.rotations, axis=2), 1, atol=1e-5)
    # The skin plays the stream back (the CLI refuses more than 1e-3 of the height).
    assert skin.max_error < 1e-3
    for f in (0, 7):
        assert np.abs(skin.play(f) - frames[f]).max() <= (skin.max_error + 1e-6) * target.height
    named = rigless.fit_skin(target, skinning, frames, part_names=[f"slot{k}" for k in range(skinning.num_parts)])
    assert named.joint_names == [f"slot{k}" for k in named.joint_parts]

    out = tmp_path / "male_walk.glb"
    report = rigless.write_skinned(target, skin, out)
    assert report["skinned_primitives"] == 2 and out.stat().st_size > 0
    described = rigless.describe(out)
    assert "clips: 1" in described and "'rigless': 8 frames" in described

    morph = tmp_path / "male_walk_morph.glb"
    rigless.write_animated_glb(morph, target, frames, fps=source.fps)
    assert morph.stat().st_size > frames.nbytes // 2

    with pytest.raises(rigless.InvalidArgumentError, match="unknown extension"):
        rigless.write_skinned(target, skin, tmp_path / "x.obj")


def test_model_info_and_health(client: Any, server: Any) -> None:
    assert client.health() == "SERVING"
    info = client.model_info()
    assert info.replica == "pytest" and info.limits["max_frames_per_stream"] == MAX_FRAMES_PER_STREAM
    assert info.num_parts == info.config["num_parts"] and len(info.weights_sha256) == 64


# ---------------------------------------------------------------------------------------
# The package itself


def test_every_public_name_is_documented_and_stubbed(rigless: ModuleType) -> None:
    """The .pyi stubs list what the module has, with the same parameter names."""
    stub = ast.parse((Path(rigless.__file__).parent / "_rigless.pyi").read_text())
    stubbed: dict[str, list[str]] = {}
    for node in stub.body:
        if isinstance(node, ast.FunctionDef):
            stubbed[node.name] = [a.arg for a in node.args.args + node.args.kwonlyargs]
        elif isinstance(node, ast.ClassDef):
            stubbed[node.name] = []
            for item in node.body:
                if isinstance(item, ast.FunctionDef):
                    stubbed[f"{node.name}.{item.name}"] = [
                        a.arg for a in item.args.args + item.args.kwonlyargs if a.arg != "self"
                    ]
    native = sys.modules["rigless._rigless"]
    for name in rigless.__all__:
        assert hasattr(rigless, name), name
        value = getattr(rigless, name)
        if getattr(value, "__module__", "") != "rigless._rigless" or name == "__version__":
            continue
        assert name in stubbed, f"{name} missing from _rigless.pyi"
        assert (value.__doc__ or "").strip(), f"{name} has no docstring"
        members = [(name, value)] if not inspect.isclass(value) else [
            (f"{name}.{m}", getattr(value, m)) for m in vars(value) if not m.startswith("_") or m == "__init__"
        ]
        for qualified, member in members:
            if qualified.endswith("__init__") and not (member.__doc__ or "").startswith("__init__("):
                continue  # no constructor: made by functions of the module
            assert qualified in stubbed, f"{qualified} missing from _rigless.pyi"
            signature = (getattr(member, "__doc__", None) or "").split("\n", 1)[0]
            match = re.match(r"\w+\((.*)\)", signature)
            if callable(member) and match:
                params = [p.split(":")[0].strip().lstrip("*") for p in match.group(1).split(", ") if p]
                params = [p for p in params if p and p not in ("self", "args")]
                assert params == [p for p in stubbed[qualified] if p != "meshes"], qualified
    assert set(stubbed) - {"__init__"} <= {
        n for n in stubbed if n.split(".")[0] in vars(native)
    }, "the stubs name something the module lacks"


def test_the_example_retargets_a_shared_clip(tmp_path: Path, server: Any, shared: Path) -> None:
    out = tmp_path / "knight.glb"
    env = {"PYTHONPATH": str(build_dir() / "python"), "PATH": "/usr/bin:/bin",
           "RIGLESS_SHARED": str(shared.parent)}
    start = time.monotonic()
    result = subprocess.run(
        [sys.executable, str(REPO / "examples/python/retarget.py"), "--server", server.address, "--out", str(out)],
        capture_output=True, text=True, timeout=300, env=env,
    )
    assert result.returncode == 0, result.stderr + result.stdout
    assert "30 frames" in result.stdout and out.stat().st_size > 0, result.stdout
    print(f"example: {time.monotonic() - start:.1f} s")


def test_sampling_at_given_times(rigless: ModuleType, shared: Path) -> None:
    path = shared / "zeroad-units/biped_clip_library.glb"
    character = rigless.load_character(path)
    clip = character.clip("walk_relax_m")
    motion = character.sample("walk_relax_m", times=[0.0, 0.1, 0.25], fps=40)
    assert len(motion) == 3 and motion.fps == 40
    np.testing.assert_array_equal(motion.frames[2], character.pose("walk_relax_m", clip.start + 0.25))
    bvh = rigless.load_motion(shared / "mocap-bvh/01_01.bvh", times=[0.0, 1 / 24, 2 / 24])
    assert bvh.fps == pytest.approx(24)
    with pytest.raises(rigless.InvalidArgumentError, match="frames or times"):
        character.sample("walk_relax_m", frames=3, times=[0.0])


def test_a_failure_mid_stream_is_raised_after_the_frames_before_it(
    rigless: ModuleType, client: Any, source: Any, target: Any
) -> None:
    bad = source.frames.copy()
    bad[5, 0, 0] = np.inf
    # Refused before anything is sent, naming frame and vertex.
    with pytest.raises(rigless.InvalidArgumentError, match="frame 5: vertex 0 has a non-finite x") as early:
        client.stream(source, bad, target)
    assert (early.value.field, early.value.frame) == ("frames", 5)
    # The server's refusal of frame 5 comes after the answers to frames 0..4.
    bad[5, 0, 0] = 1e31
    stream = client.stream(source, bad, target, buffer=16)
    got: list[int] = []
    with pytest.raises(rigless.InvalidArgumentError) as error:
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:
            got += [index for index, _ in stream.poll()]
            assert not stream.done
            time.sleep(0.005)
    assert got == [0, 1, 2, 3, 4] and error.value.frame == 5


def make_certificates(folder: Path) -> None:
    """A CA, and server and client certificates for localhost (openssl, as service_test)."""
    script = (
        "set -e; openssl req -x509 -newkey rsa:2048 -nodes -days 1 -subj /CN=rigless-test-ca"
        " -keyout ca.key -out ca.pem 2>/dev/null; for n in server client; do"
        " openssl req -newkey rsa:2048 -nodes -subj /CN=$n -keyout $n.key -out $n.csr 2>/dev/null;"
        " printf 'subjectAltName=DNS:localhost,IP:127.0.0.1' > $n.ext;"
        " openssl x509 -req -in $n.csr -CA ca.pem -CAkey ca.key -CAcreateserial -days 1"
        " -extfile $n.ext -out $n.pem 2>/dev/null; done"
    )
    subprocess.run(["bash", "-c", script], cwd=folder, check=True)


def test_token_and_mutual_tls(rigless: ModuleType, cli: Path, source: Any, target: Any, tmp_path: Path) -> None:
    from conftest import TINY_MODEL

    (tmp_path / "token").write_text("s3cret\n")
    make_certificates(tmp_path)
    flags = {
        "auth-token-file": tmp_path / "token",
        "tls-cert": tmp_path / "server.pem",
        "tls-key": tmp_path / "server.key",
        "tls-client-ca": tmp_path / "ca.pem",
    }
    with rigless.LocalServer(TINY_MODEL, binary=cli, threads=1, flags=flags) as server:
        tls = {"ca": tmp_path / "ca.pem", "cert": tmp_path / "client.pem", "key": tmp_path / "client.key",
               "server_name": "localhost"}
        good = rigless.Client(server.address, token="s3cret", tls=tls)
        assert good.retarget(source, source.frames[:2], target).shape[0] == 2
        # PEM text works as well as paths.
        pem = {k: (Path(v).read_text() if k != "server_name" else v) for k, v in tls.items()}
        assert rigless.Client(server.address, token="s3cret", tls=pem).health() == "SERVING"
        with pytest.raises(rigless.AuthenticationError) as refused:
            rigless.Client(server.address, token="wrong", tls=tls, max_attempts=1).model_info()
        assert isinstance(refused.value, PermissionError)
        with pytest.raises(rigless.Error):
            rigless.Client(server.address, token="s3cret", tls=True, max_attempts=1).model_info()
        with pytest.raises(rigless.InvalidArgumentError, match="both 'cert' and 'key'"):
            rigless.Client(server.address, tls={"cert": tmp_path / "client.pem"})
