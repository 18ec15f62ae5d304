"""bf16 inference on CPUs without bf16 units: the same numbers through fp32 kernels."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from retinakit.vision import precision
from retinakit.vision.models import build_model, to_input
from retinakit.vision.precision import Bf16ByFp32Kernels, autocast
from tests.test_vision_spatial import pixel_grid


def _network(architecture: str) -> torch.nn.Module:
    torch.manual_seed(0)
    net = build_model(architecture)
    if "spatial" in architecture:
        net.set_positions(pixel_grid(16, 24))  # every cortical pixel of a 16 x 24 cortex
    # batch-norm statistics away from the defaults, as a trained network has them
    for module in net.modules():
        if isinstance(module, torch.nn.BatchNorm2d):
            module.running_mean.uniform_(-0.5, 0.5)
            module.running_var.uniform_(0.5, 2.0)
    return net.eval()


@pytest.mark.parametrize("architecture", ["resnet64", "resnet128_coord_spatial_offset"])
def test_bf16_by_fp32_kernels_is_bf16_not_fp32(architecture):
    """The emulation gives bf16 autocast's answers, much nearer them than fp32 is, with the
    same dtypes out of every lowered operation (a pooled and a spatial head)."""
    net = _network(architecture)
    images = np.random.default_rng(1).integers(0, 256, (4, 16, 24, 3), dtype=np.uint8)
    x = to_input(images)
    with torch.no_grad():
        with torch.autocast("cpu", dtype=torch.bfloat16):
            native = net(x).float()
            native_features = net.features(x)
        with Bf16ByFp32Kernels():
            emulated = net(x).float()
            emulated_features = net.features(x)
        fp32 = net(x)
    assert emulated_features.dtype == native_features.dtype == torch.bfloat16
    off_emulated = (emulated - native).abs().max().item()
    off_fp32 = (fp32 - native).abs().max().item()
    assert off_fp32 > 0  # bf16 changes the answer at all here ...
    assert off_emulated <= off_fp32 / 10  # ... and the emulation keeps nearly all of it
    assert off_emulated < 1e-4


def test_inference_uses_the_emulation_only_where_bf16_has_no_units(monkeypatch):
    cpu = torch.device("cpu")
    monkeypatch.setattr(precision, "native_bf16", lambda device: False)
    assert isinstance(autocast(cpu, "bf16", inference=True), Bf16ByFp32Kernels)
    assert isinstance(autocast(cpu, "bf16"), torch.autocast)  # training: torch's autocast
    assert not isinstance(autocast(cpu, "fp32", inference=True), Bf16ByFp32Kernels)
    monkeypatch.setattr(precision, "native_bf16", lambda device: True)
    assert isinstance(autocast(cpu, "bf16", inference=True), torch.autocast)
