"""Training and inference speed of ResNet64/ResNet128 at a cortical-image size.

Training: SGD steps (forward, MSE, backward, update) on batches of random uint8 cortical images;
inference: ``eval()`` forward passes without gradients. Each figure is images per second after
``warmup`` untimed steps, on CPU (all threads) and on CUDA when available, in fp32 and in bf16
mixed precision (what ``train-vision --precision`` runs: channels-last weights, bf16 autocast).
The default size is
the paper's: the 50k-node retina's cortical image (~246 x 468) scaled by 0.7, about 172 x 328.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import torch

# torch and the models are imported in the functions: `retinakit bench vision --help` shows
# DEFAULT_CORTICAL_SHAPE without loading torch (#55).

#: Cortical image (height, width) of the 50k-node retina scaled by 0.7 (the paper's training size).
DEFAULT_CORTICAL_SHAPE = (172, 328)


@dataclass
class VisionBenchResult:
    """Throughput of one architecture on one device."""

    architecture: str
    device: str
    height: int
    width: int
    batch_size: int
    n_parameters: int
    train_images_per_s: float
    infer_images_per_s: float
    precision: str = "fp32"


def _sync(device: torch.device) -> None:
    import torch

    if device.type == "cuda":
        torch.cuda.synchronize(device)


def bench_architecture(
    architecture: str,
    device: torch.device,
    height: int,
    width: int,
    batch_size: int = 32,
    steps: int = 3,
    warmup: int = 1,
    seed: int = 0,
    precision: str = "fp32",
) -> VisionBenchResult:
    """Images per second of training and of inference for one architecture on one device."""
    import torch
    from torch import nn

    from retinakit.vision.models import build_model, count_parameters
    from retinakit.vision.precision import autocast

    torch.manual_seed(seed)
    model = build_model(architecture).to(device, memory_format=torch.channels_last)
    gen = torch.Generator().manual_seed(seed)
    # NHWC pixels seen as NCHW, like retinakit.vision.models.to_input gives them.
    x = torch.randint(0, 256, (batch_size, height, width, 3), dtype=torch.uint8, generator=gen)
    x = x.to(device).permute(0, 3, 1, 2)
    y = (torch.rand(batch_size, 2, generator=gen) * 2 - 1).to(device)
    opt = torch.optim.SGD(model.parameters(), lr=0.01, momentum=0.9, weight_decay=1e-5)
    loss_fn = nn.MSELoss()
    if device.type == "cuda":
        torch.backends.cudnn.benchmark = True

    def train_step() -> None:
        opt.zero_grad(set_to_none=True)
        with autocast(device, precision):
            prediction = model(x)
        loss_fn(prediction.float(), y).backward()
        opt.step()

    def infer_step() -> None:
        with torch.no_grad(), autocast(device, precision, inference=True):
            model(x)

    rates = []
    for mode, step in (("train", train_step), ("eval", infer_step)):
        model.train(mode == "train")
        for _ in range(warmup):
            step()
        _sync(device)
        start = time.perf_counter()
        for _ in range(steps):
            step()
        _sync(device)
        rates.append(steps * batch_size / (time.perf_counter() - start))
    return VisionBenchResult(
        architecture,
        str(device),
        height,
        width,
        batch_size,
        count_parameters(model),
        rates[0],
        rates[1],
        precision,
    )


def bench_vision(
    architectures: tuple[str, ...] = ("resnet64", "resnet128"),
    shape: tuple[int, int] = DEFAULT_CORTICAL_SHAPE,
    batch_size: int = 32,
    steps: int = 3,
    warmup: int = 1,
    devices: tuple[str, ...] | None = None,
    num_threads: int = 0,
    precisions: tuple[str, ...] | None = None,
) -> list[VisionBenchResult]:
    """Benchmark every architecture on every device (default: CPU, and CUDA when available)
    in every precision (default: all of ``retinakit.vision.precision.PRECISIONS``)."""
    import torch

    from retinakit.threads import set_threads
    from retinakit.vision.precision import PRECISIONS

    if precisions is None:
        precisions = PRECISIONS
    set_threads(num_threads)
    if devices is None:
        devices = ("cpu", "cuda") if torch.cuda.is_available() else ("cpu",)
    return [
        bench_architecture(arch, torch.device(dev), shape[0], shape[1], batch_size, steps, warmup,
                           precision=precision)
        for dev in devices
        for precision in precisions
        for arch in architectures
    ]
