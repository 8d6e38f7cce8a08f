import json
import struct

import pytest
import torch

from conftest import TINY
from rigless_train import export, tensor_names
from rigless_train.config import PAPER, SMALL, ModelConfig
from rigless_train.data_types import collate
from rigless_train.model import PoseTransferModel
from rigless_train.safetensors_io import SafetensorsError, read_safetensors, write_safetensors


def test_safetensors_round_trip(tmp_path):
    tensors = {
        "a": torch.randn(3, 4),
        "b": torch.arange(10, dtype=torch.int32).reshape(2, 5),
        "c": torch.tensor([True, False]),
        "d": torch.randn(2, dtype=torch.float64),
        "e": torch.zeros(0, 3),
        "s": torch.tensor(3.5),
    }
    path = tmp_path / "x.safetensors"
    write_safetensors(path, tensors, {"k": "v"})
    raw = path.read_bytes()
    (length,) = struct.unpack("<Q", raw[:8])
    assert (8 + length) % 8 == 0
    assert json.loads(raw[8 : 8 + length])["__metadata__"] == {"k": "v"}
    back, meta = read_safetensors(path)
    assert meta == {"k": "v"} and list(back) == list(tensors)
    for name, t in tensors.items():
        assert back[name].dtype == t.dtype and torch.equal(back[name], t)


def test_truncated_and_corrupt_files_are_rejected(tmp_path):
    path = tmp_path / "x.safetensors"
    write_safetensors(path, {"a": torch.randn(8, 8)}, {})
    raw = path.read_bytes()
    cases = {
        "truncated data": raw[:-4],
        "trailing bytes": raw + b"\0" * 8,
        "short": raw[:5],
        "huge header length": struct.pack("<Q", 1 << 40) + raw[8:],
        "bad json": raw[:8] + b"x" + raw[9:],
    }
    header = json.loads(raw[8 : 8 + struct.unpack("<Q", raw[:8])[0]])
    header["a"]["shape"] = [8, 9]
    text = json.dumps(header).encode()
    text += b" " * (-(8 + len(text)) % 8)
    cases["shape mismatch"] = struct.pack("<Q", len(text)) + text + raw[-256:]
    for what, data in cases.items():
        bad = tmp_path / "bad.safetensors"
        bad.write_bytes(data)
        with pytest.raises(SafetensorsError, match="bad.safetensors"):
            read_safetensors(bad)
            pytest.fail(f"accepted a file with {what}")


@pytest.mark.parametrize("cfg", [PAPER, SMALL, TINY], ids=["paper", "small", "tiny"])
def test_tensor_names_match_model(cfg):
    state = PoseTransferModel(cfg).state_dict()
    names = {k for k in state if not k.endswith("num_batches_tracked")}
    expected = tensor_names.expected_tensors(cfg)
    assert names == set(expected)
    for name, shape in expected.items():
        assert tuple(state[name].shape) == shape, name


def test_export_load_round_trip_gives_identical_outputs(tmp_path, tiny_dataset):
    torch.manual_seed(0)
    model = PoseTransferModel(TINY)
    b = collate([tiny_dataset.sample(i, 3) for i in range(2)], "cpu")
    model.train()
    model(b.source.graph, b.source_posed, b.target.graph)  # move BN running statistics
    path = tmp_path / "m.safetensors"
    export.export_weights(model, path, {"data": "test"})
    cfg, tensors, meta = export.read_weights(path)
    assert cfg == TINY and meta["format"] == "rigless-weights" and meta["format_version"] == "1"
    assert ModelConfig.from_json(meta["model_config"]) == TINY
    assert list(tensors) == list(tensor_names.expected_tensors(TINY))
    loaded = export.load_model(path)
    model.eval()
    with torch.no_grad():
        a = model(b.source.graph, b.source_posed, b.target.graph).vertices
        c = loaded(b.source.graph, b.source_posed, b.target.graph).vertices
    assert torch.equal(a, c)


def test_weights_with_missing_or_misshaped_tensors_are_rejected(tmp_path):
    model = PoseTransferModel(TINY)
    tensors = export.model_tensors(model)
    meta = export.weights_metadata(TINY, {})
    path = tmp_path / "m.safetensors"
    missing = dict(tensors)
    missing.pop("decoder.lin0.bias")
    write_safetensors(path, missing, meta)
    with pytest.raises(SafetensorsError, match="missing"):
        export.read_weights(path)
    wrong = dict(tensors)
    wrong["decoder.lin0.bias"] = torch.zeros(3)
    write_safetensors(path, wrong, meta)
    with pytest.raises(SafetensorsError, match="decoder.lin0.bias"):
        export.read_weights(path)
    write_safetensors(path, tensors, {**meta, "format_version": "2"})
    with pytest.raises(SafetensorsError, match="format_version"):
        export.read_weights(path)


def test_golden_file_holds_inputs_and_intermediates(tmp_path, tiny_dataset):
    torch.manual_seed(1)
    model = PoseTransferModel(TINY).eval()
    weights = tmp_path / "m.safetensors"
    export.export_weights(model, weights, {})
    s = tiny_dataset.sample(0, 5)
    golden = tmp_path / "g.safetensors"
    export.write_golden(model, weights, golden, s.source.rest, s.source.faces, s.source_posed,
                        s.target.rest, s.target.faces, "tiny test")
    tensors, meta = read_safetensors(golden)
    assert tuple(tensors) == tensor_names.GOLDEN_INPUTS + tensor_names.GOLDEN_OUTPUTS
    assert meta["format"] == "rigless-golden"
    k = TINY.num_parts
    assert tensors["T_hat"].shape == (k, 7)
    assert tensors["target.W"].shape == (s.target.num_vertices, k)
    with torch.no_grad():
        out = model(*_graphs(s)).vertices
    assert torch.equal(tensors["output.vertices"], out)


def _graphs(s):
    b = collate([s], "cpu")
    return b.source.graph, b.source_posed, b.target.graph
