import json
import torch

from conftest import TINY
from rigless_train import export
from rigless_train.data_types import collate
from rigless_train.losses import LossConfig, compute_losses
from rigless_train.model import PoseTransferModel
from rigless_train.safetensors_io import read_safetensors
from rigless_train.train import EpochSampler, TrainConfig, Trainer, main

TINY_SPEC = {"preset": "small", **{k: list(v) if isinstance(v, tuple) else v
                                   for k, v in TINY.__dict__.items()}}
DATA = {"kind": "synthetic", "num_characters": 4, "resolution": 0.3, "spread_samples": 32,
        "length": 64}


def _config(tmp_path, **kw):
    return TrainConfig(model=TINY_SPEC, data=DATA, out_dir=str(tmp_path), batch_size=2,
                       lr=1e-3, log_every=1, checkpoint_every=100, **kw)


def test_one_optimiser_step_lowers_the_loss_on_a_fixed_batch(tiny_dataset):
    # With the skinning predictor frozen the analytic targets (T^s, the target's Kabsch fits,
    # the pseudo ground truth) stay put, so the loss is a fixed function of the parameters
    # being optimised and a small step along its gradient must lower it.
    torch.manual_seed(0)
    model = PoseTransferModel(TINY)
    model.predictor.requires_grad_(False)
    batch = collate([tiny_dataset.sample(i, 2) for i in range(2)], "cpu")
    opt = torch.optim.AdamW([p for p in model.parameters() if p.requires_grad], lr=1e-3)

    def loss():
        torch.manual_seed(1)  # same skinning pairs each time
        return compute_losses(model, batch, LossConfig())["total"]

    before = loss()
    opt.zero_grad()
    before.backward()
    opt.step()
    with torch.no_grad():
        after = loss()
    assert float(after) < float(before) - 1e-4


def test_resume_reproduces_the_next_step_exactly(tmp_path):
    straight = Trainer(_config(tmp_path / "a"))
    for _ in range(3):
        straight.step()
    first = Trainer(_config(tmp_path / "b"))
    first.step()
    first.step()
    first.save_checkpoint()
    resumed = Trainer(_config(tmp_path / "b"))
    assert resumed.iteration == 2
    resumed.step()
    a, b = straight.model.state_dict(), resumed.model.state_dict()
    assert all(torch.equal(a[k], b[k]) for k in a)


def test_sampler_visits_every_index_once_per_epoch():
    s = EpochSampler(5, seed=3)
    seen = [s.next()[0] for _ in range(5)]
    assert sorted(seen) == list(range(5))
    state = s.state_dict()
    nxt = s.next()
    s2 = EpochSampler(5, seed=3)
    s2.load_state_dict(state)
    assert s2.next() == nxt


def test_cli_run_writes_logs_plot_checkpoint_and_weights(tmp_path):
    cfg = tmp_path / "c.json"
    cfg.write_text(json.dumps({"model": TINY_SPEC, "data": DATA, "out_dir": str(tmp_path / "run"),
                               "iterations": 2, "batch_size": 2, "log_every": 1,
                               "checkpoint_every": 1, "validation": {"num_samples": 1},
                               "validate_every": 2}))
    assert main(["--config", str(cfg)]) == 0
    run = tmp_path / "run"
    for name in ("log.csv", "loss_curves.png", "checkpoint.pt", "model.safetensors",
                 "validation.csv"):
        assert (run / name).exists(), name
    rows = (run / "log.csv").read_text().splitlines()
    assert rows[0].startswith("iteration,it_per_s,reconstruction") and len(rows) == 3
    _, meta = read_safetensors(run / "model.safetensors")
    assert json.loads(meta["training_data"])["iterations"] == 2
    # Warm start from the exported file reproduces its weights.
    warm = Trainer(_config(tmp_path / "w", warm_start=str(run / "model.safetensors")))
    exported = export.model_tensors(warm.model)
    original, _ = read_safetensors(run / "model.safetensors")
    assert all(torch.equal(exported[k], original[k]) for k in original)
