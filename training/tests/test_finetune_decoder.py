import json

import torch

from conftest import TINY
from rigless_train import export
from rigless_train.data_types import collate
from rigless_train.finetune_decoder import (DecoderFinetuner, FinetuneConfig, cache_sample,
                                            decoder_losses, main)
from rigless_train.model import PoseTransferModel
from rigless_train.safetensors_io import read_safetensors

DATA = {"kind": "synthetic", "num_characters": 4, "resolution": 0.3, "spread_samples": 0,
        "length": 64}


def _weights(tmp_path, randomise_decoder: bool = True):
    torch.manual_seed(0)
    model = PoseTransferModel(TINY)
    if randomise_decoder:  # the residual decoder starts at zero: give it an output
        with torch.no_grad():
            for p in model.decoder.parameters():
                p.normal_(0, 0.1)
    path = tmp_path / "init.safetensors"
    export.export_weights(model, path, {"test": True})
    return path


def test_cached_prediction_equals_the_full_model(tmp_path, tiny_dataset):
    model = export.load_model(_weights(tmp_path))
    cfg = FinetuneConfig(edge=0.0, transformation=0.0)
    cached = cache_sample(model, tiny_dataset, 3, 11, torch.device("cpu"))
    sample = tiny_dataset.sample(3, 11)
    b = collate([sample], "cpu")
    with torch.no_grad():
        full = model(b.source.graph, b.source_posed, b.target.graph).vertices
        losses = decoder_losses(model, [cached], cfg, torch.device("cpu"))
    assert torch.allclose(cached.posed, b.target_posed)
    assert torch.allclose(losses["reconstruction"], (full - b.target_posed).abs().mean(),
                          rtol=1e-5, atol=1e-7)


def test_finetuning_changes_only_the_decoder_and_lowers_the_training_loss(tmp_path):
    init = _weights(tmp_path, randomise_decoder=False)
    cfg = FinetuneConfig(init=str(init), data=DATA, out_dir=str(tmp_path / "run"), samples=12,
                         holdout=4, iterations=60, batch_size=4, lr=3e-3, log_every=20,
                         checkpoint_every=30)
    tuner = DecoderFinetuner(cfg)
    tuner.build_cache()
    train = tuner.cache[:8]
    with torch.no_grad():
        before = float(decoder_losses(tuner.model, train, cfg, tuner.device)["total"])
    tuner.run()
    with torch.no_grad():
        after = float(decoder_losses(tuner.model, train, cfg, tuner.device)["total"])
    assert after < before
    original, _ = read_safetensors(init)
    tuned, meta = read_safetensors(tmp_path / "run" / "model.safetensors")
    for name, tensor in original.items():
        if name.startswith("decoder."):
            continue
        assert torch.equal(tensor, tuned[name]), name
    assert any(not torch.equal(original[n], tuned[n]) for n in original if n.startswith("decoder."))
    assert json.loads(meta["training_data"])["decoder_finetune"]["iterations"] == 60
    for name in ("cache.pt", "checkpoint.pt", "log.csv", "holdout.csv"):
        assert (tmp_path / "run" / name).exists(), name


def test_cli_resumes_from_its_checkpoint_and_exports(tmp_path):
    init = _weights(tmp_path)
    cfg_path = tmp_path / "ft.json"
    cfg_path.write_text(json.dumps({"init": str(init), "data": DATA,
                                    "out_dir": str(tmp_path / "run"), "samples": 6, "holdout": 2,
                                    "iterations": 4, "batch_size": 2, "log_every": 2,
                                    "checkpoint_every": 2}))
    assert main(["--config", str(cfg_path), "--iterations", "2"]) == 0
    state = torch.load(tmp_path / "run" / "checkpoint.pt")
    assert state["iteration"] == 2
    assert main(["--config", str(cfg_path)]) == 0
    assert torch.load(tmp_path / "run" / "checkpoint.pt")["iteration"] == 4
    out = tmp_path / "exported.safetensors"
    assert main(["--config", str(cfg_path), "--export-only", str(out)]) == 0
    assert export.load_model(out).cfg == TINY


def test_trainable_part_codes_reproduce_the_cached_inputs_and_stay_in_the_encoder_head(tmp_path):
    init = _weights(tmp_path)
    cfg = FinetuneConfig(init=str(init), data=DATA, out_dir=str(tmp_path / "run"), samples=6,
                         holdout=2, iterations=10, batch_size=2, lr=3e-3, log_every=5,
                         checkpoint_every=5, train_part_codes=True)
    tuner = DecoderFinetuner(cfg)
    tuner.build_cache()
    with torch.no_grad():
        a = decoder_losses(tuner.model, tuner.cache[:2], cfg, tuner.device)
        b = decoder_losses(tuner.model, tuner.cache[:2],
                           FinetuneConfig(**{**cfg.__dict__, "train_part_codes": False}),
                           tuner.device)
    assert torch.allclose(a["total"], b["total"], rtol=1e-5)
    tuner.run()
    original, _ = read_safetensors(init)
    tuned, _ = read_safetensors(tmp_path / "run" / "model.safetensors")
    changed = {n for n in original if not torch.equal(original[n], tuned[n])}
    assert changed and all(n.startswith(("decoder.", "encoder.part.")) for n in changed), changed
    assert not any("running" in n for n in changed)


def test_export_residual_scale_shrinks_only_the_last_decoder_layer(tmp_path):
    init = _weights(tmp_path)
    cfg = FinetuneConfig(init=str(init), data=DATA, out_dir=str(tmp_path / "run"), samples=4,
                         holdout=1, export_residual_scale=0.5)
    tuner = DecoderFinetuner(cfg)
    tuner.export(tmp_path / "half.safetensors")
    original, _ = read_safetensors(init)
    half, _ = read_safetensors(tmp_path / "half.safetensors")
    last = f"decoder.lin{len(TINY.decoder_widths)}."
    for name, tensor in original.items():
        want = 0.5 * tensor if name.startswith(last) else tensor
        assert torch.equal(half[name], want), name
    kept = tuner.model.decoder.state_dict()[last[len("decoder."):] + "weight"]
    assert torch.equal(kept, original[last + "weight"])  # the model itself is not shrunk


def test_cache_is_extended_with_the_extension_data_and_rebuilt_when_its_key_changes(tmp_path):
    init = _weights(tmp_path)
    base = dict(init=str(init), data=DATA, out_dir=str(tmp_path / "run"), holdout=1)
    small = DecoderFinetuner(FinetuneConfig(samples=3, **base))
    small.build_cache()
    ext = {**DATA, "pose_sigma": 0.8}
    big = DecoderFinetuner(FinetuneConfig(samples=5, data_extension=ext, extension_from=3, **base))
    big.build_cache()
    assert len(big.cache) == 5
    assert all(torch.equal(a.posed, b.posed) for a, b in zip(small.cache, big.cache))
    fresh = DecoderFinetuner(FinetuneConfig(samples=5, data_extension=ext, extension_from=3,
                                            **{**base, "out_dir": str(tmp_path / "fresh")}))
    fresh.build_cache()
    assert all(torch.equal(a.posed, b.posed) for a, b in zip(fresh.cache, big.cache))
    other = DecoderFinetuner(FinetuneConfig(samples=5, cache_seed=5, **base))
    other.build_cache()  # another key: recomputed, not reused
    assert not torch.equal(other.cache[0].posed, big.cache[0].posed)
