"""ResNet64 and ResNet128 (the paper's Tables I and II) on cortical images.

Both networks have five 3x3 convolutions with batch norm after each (conv -> BN -> ReLU, ResNet
style), two residual blocks (conv2: identity skip; conv3: first conv stride 2 and a 1x1 stride-2
projection with BN on its skip), global average pooling and a fully connected layer to the two
outputs (u, v) squashed by tanh into [-1, 1].

=========  ======  ========  =====================  =====================
layer      kernel  stride    ResNet64 filters       ResNet128 filters
=========  ======  ========  =====================  =====================
conv1      3x3     1         64                     18
conv2_1/2  3x3     1         64                     18
conv3_1    3x3     2         64                     128
conv3_2    3x3     1         64                     128
avg pool   -       -         64 (the features)      128 (the features)
fc         -       -         2 (tanh)               2 (tanh)
=========  ======  ========  =====================  =====================

``resnet64_coord`` and ``resnet128_coord`` are the same networks with two *coordinate channels*
appended to the normalised input (the cortical pixel's column and row, each in [-1, 1]; conv1
takes 5 channels, +1,152 / +324 parameters): CoordConv (Liu et al., 2018). Why: with 3x3
convolutions (13 px receptive field) and global average pooling, the paper's networks see
*what* is in the image but hardly *where*; they find a blue cube's position from cues a fixed
object gives (its size and shape in the cortex change with where it lies), which objects of any
size and shape do not. The coordinates put "where" back into the features.

Input: a tensor of raw pixel values, either uint8 or float in [0, 255], channel-first
``(B, 3, H, W)``; any H, W (global pooling). The model normalises it itself with per-channel
``mean``/``std`` buffers (set from the training split by ``train_vision``; saved with the weights),
so callers never normalise. :func:`to_input` turns channel-last uint8 images ``(B, H, W, 3)`` (the
artifact layout) into that tensor.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch
from torch import nn

#: Architecture name -> (conv1/conv2 filters, conv3 filters).
#: name -> (conv1/conv2 filters, conv3 filters); "_coord": with coordinate input channels.
ARCHITECTURES: dict[str, tuple[int, int]] = {
    "resnet64": (64, 64), "resnet128": (18, 128),
    "resnet64_coord": (64, 64), "resnet128_coord": (18, 128),
}
#: Channels a "_coord" network adds to its input.
COORD_CHANNELS = 2

#: Parameter counts the paper states for each architecture (Tables I and II).
PAPER_PARAMETERS: dict[str, int] = {"resnet64": 155_000, "resnet128": 174_000}


def _conv_bn(cin: int, cout: int, stride: int = 1) -> tuple[nn.Conv2d, nn.BatchNorm2d]:
    # No conv bias: the batch norm that follows has its own shift.
    return nn.Conv2d(cin, cout, 3, stride=stride, padding=1, bias=False), nn.BatchNorm2d(cout)


class ResidualBlock(nn.Module):
    """Two 3x3 conv-BN layers with a skip; a 1x1 conv-BN projection when shape changes."""

    def __init__(self, cin: int, cout: int, stride: int = 1) -> None:
        super().__init__()
        self.conv1, self.bn1 = _conv_bn(cin, cout, stride)
        self.conv2, self.bn2 = _conv_bn(cout, cout)
        self.projection: nn.Module = nn.Identity()
        if stride != 1 or cin != cout:
            self.projection = nn.Sequential(
                nn.Conv2d(cin, cout, 1, stride=stride, bias=False), nn.BatchNorm2d(cout)
            )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        out = torch.relu(self.bn1(self.conv1(x)))
        out = self.bn2(self.conv2(out))
        return torch.relu(out + self.projection(x))


class CorticalResNet(nn.Module):
    """The paper's small ResNet: conv1, residual conv2, strided residual conv3, pool, fc, tanh.

    ``forward(x)`` gives (B, 2) (u, v) in [-1, 1]; ``features(x)`` the pooled (B, feature_dim)
    vector (the network without its fc layer). See the module docstring for the input format.
    """

    def __init__(self, architecture: str) -> None:
        super().__init__()
        if architecture not in ARCHITECTURES:
            raise ValueError(
                f"unknown architecture {architecture!r} (expected one of {sorted(ARCHITECTURES)})"
            )
        width, width3 = ARCHITECTURES[architecture]
        self.architecture = architecture
        self.feature_dim = width3
        self.coord = architecture.endswith("_coord")
        self.conv1, self.bn1 = _conv_bn(3 + COORD_CHANNELS * self.coord, width)
        self.conv2 = ResidualBlock(width, width)
        self.conv3 = ResidualBlock(width, width3, stride=2)
        self.pool = nn.AdaptiveAvgPool2d(1)
        self.fc = nn.Linear(width3, 2)
        # Input normalisation (raw 0-255 pixels -> zero mean, unit std per channel).
        self.register_buffer("mean", torch.full((3,), 127.5))
        self.register_buffer("std", torch.full((3,), 127.5))

    def set_normalisation(self, mean: Sequence[float], std: Sequence[float]) -> None:
        """Set the per-channel mean and std (of raw 0-255 pixel values) the input is scaled by."""
        self.mean.copy_(torch.as_tensor(np.asarray(mean, dtype=np.float32)))
        self.std.copy_(torch.as_tensor(np.maximum(np.asarray(std, dtype=np.float32), 1e-3)))

    def _normalise(self, x: torch.Tensor) -> torch.Tensor:
        if x.ndim != 4 or x.shape[1] != 3:
            raise ValueError(f"expected input of shape (B, 3, H, W), got {tuple(x.shape)}")
        x = x.to(self.mean.dtype)
        return (x - self.mean.view(1, 3, 1, 1)) / self.std.view(1, 3, 1, 1)

    def features(self, x: torch.Tensor) -> torch.Tensor:
        """The globally pooled feature vector, (B, feature_dim)."""
        x = self._normalise(x)
        if self.coord:
            x = with_coordinates(x)
        out = torch.relu(self.bn1(self.conv1(x)))
        out = self.conv3(self.conv2(out))
        return torch.flatten(self.pool(out), 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Predicted (u, v) in [-1, 1], (B, 2)."""
        return torch.tanh(self.fc(self.features(x)))


class ResNet64(CorticalResNet):
    """Table I: 64 filters in every layer, 64-d features, ~155k parameters."""

    def __init__(self) -> None:
        super().__init__("resnet64")


class ResNet128(CorticalResNet):
    """Table II: 18 filters in conv1/conv2, 128 in conv3, 128-d features, ~174k parameters."""

    def __init__(self) -> None:
        super().__init__("resnet128")


def with_coordinates(x: torch.Tensor) -> torch.Tensor:
    """(B, C, H, W) -> (B, C + 2, H, W): the column and the row of each pixel, in [-1, 1]."""
    b, _, h, w = x.shape
    # the explicit cast: the ONNX exporter makes linspace float64, which its Conv refuses
    cols = torch.linspace(-1.0, 1.0, w, device=x.device).to(x.dtype).view(1, 1, 1, w)
    rows = torch.linspace(-1.0, 1.0, h, device=x.device).to(x.dtype).view(1, 1, h, 1)
    return torch.cat([x, cols.expand(b, 1, h, w), rows.expand(b, 1, h, w)], dim=1)


def resnet64() -> ResNet64:
    """A freshly initialised ResNet64 (torchvision-style factory)."""
    return ResNet64()


def resnet128() -> ResNet128:
    """A freshly initialised ResNet128 (torchvision-style factory)."""
    return ResNet128()


def build_model(architecture: str) -> CorticalResNet:
    """The network named ``architecture`` (one of :data:`ARCHITECTURES`)."""
    factories = {"resnet64": ResNet64, "resnet128": ResNet128}
    if architecture not in factories:
        return CorticalResNet(architecture)  # raises the one-line "unknown architecture" error
    return factories[architecture]()


def count_parameters(model: nn.Module) -> int:
    """Number of trainable parameters."""
    return sum(p.numel() for p in model.parameters() if p.requires_grad)


def to_input(images: np.ndarray | torch.Tensor, device: torch.device | str = "cpu") -> torch.Tensor:
    """Channel-last images ``(B, H, W, 3)`` (uint8) as the network's ``(B, 3, H, W)`` input.

    The pixels stay uint8 on the way to the device (4x less to copy); the model converts them.
    """
    if isinstance(images, np.ndarray):
        images = torch.from_numpy(np.ascontiguousarray(images))
    if images.ndim == 3:
        images = images.unsqueeze(0)
    if images.ndim != 4 or images.shape[-1] != 3:
        raise ValueError(f"expected images of shape (B, H, W, 3), got {tuple(images.shape)}")
    return images.to(device, non_blocking=True).permute(0, 3, 1, 2)


#: Numerics a network is trained (and then run) in: "fp32", or "bf16" (bfloat16 autocast).
PRECISIONS = ("fp32", "bf16")


def autocast(device: torch.device, precision: str):
    """The autocast context of ``precision`` ("bf16": bfloat16 mixed precision; "fp32": off)."""
    return torch.autocast(device.type, dtype=torch.bfloat16, enabled=precision == "bf16")
