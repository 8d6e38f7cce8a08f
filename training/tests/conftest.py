"""Shared fixtures: a tiny model configuration and tiny synthetic data (fast on 2 cores)."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from rigless_train.config import ModelConfig  # noqa: E402
from rigless_train.synthetic import SyntheticDataset  # noqa: E402

TINY = ModelConfig(
    num_parts=8,
    trunk_widths=(8, 16, 16),
    predictor_widths=(16, 16, 16),
    encoder_local_width=16,
    encoder_global_width=16,
    part_code_width=8,
    decoder_widths=(16, 16, 16),
)


@pytest.fixture(autouse=True)
def _single_thread() -> None:
    torch.set_num_threads(1)


@pytest.fixture(scope="session")
def tiny_dataset() -> SyntheticDataset:
    return SyntheticDataset(num_characters=4, resolution=0.3, spread_samples=32, length=64)


def pytest_configure(config: pytest.Config) -> None:
    # The scatter_reduce reference is flagged "beta" by torch 1.13; that is expected.
    config.addinivalue_line("filterwarnings", "ignore:scatter_reduce:UserWarning")
