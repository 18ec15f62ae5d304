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

``..._spatial`` networks (``resnet64_spatial``, ``resnet64_coord_spatial``, ...) keep the
convolutions and replace the pooling + fc head by a *spatial soft-argmax* (Levine et al., 2016):
a 1x1 convolution scores every cell of the conv3 map, a softmax over the cells turns the scores
into a probability map, and (u, v) is the expected camera-image position under that map. Each
cortical cell's camera-image position is known from the retina (see ``vision/positions.py``);
the model carries it as the ``positions`` buffer, (3, Hc, Wc): u, v and whether a node covers the
cell. Why: the pooled regression head must learn every background's statistics to tell where an
object is, and fails on table textures it has not seen; the soft-argmax only has to score
"object here" locally (a 13 px receptive field) and reads the position off the retina's own
geometry. The pooled features (``features``) are unchanged, so feature agents work with any
head.

``..._spatial_offset`` adds *votes*: a second 1x1 convolution gives every cell an offset (at most
``OFFSET_RANGE`` in u and v) from its own position to the object's centre, and (u, v) is the
expected cell position plus the expected offset under the same map. Why: the soft-argmax finds
the middle of what looks like the object, but the target is its bounding box's centre, which an
asymmetric shape (the duck's head, an L-shaped random_urdf) moves away from there; the cells on
the object see its local shape and can say by how much (Hough voting, CenterNet's offsets). Zero
offsets at first: it starts as the plain spatial head it is fine-tuned from.

``..._spatial_offset_context`` lets every cell's score see the whole image: a small MLP (1x1
convolutions, ``CONTEXT_HIDDEN`` channels) of the cell's features *and* the image's pooled
features adds to the cell's score. Why: a cell's 13 px receptive field cannot tell an object
from one of a table's many flecks or stripe edges that look like it; "what is everywhere in this
image" can (the object is the odd one out). A linear term in the pooled features alone would add
the same to every cell, which the softmax ignores, hence the MLP on both. Its last layer starts
at zero: the votes head it is fine-tuned from.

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

#: The paper's two networks: name -> (conv1/conv2 filters, conv3 filters).
BASE_ARCHITECTURES: dict[str, tuple[int, int]] = {"resnet64": (64, 64), "resnet128": (18, 128)}
#: The heads: pooled features + fc, soft-argmax, soft-argmax with offset votes, and with votes and
#: scores that see the whole image.
HEADS = ("", "_spatial", "_spatial_offset", "_spatial_offset_context")
#: Every architecture: a base name, "_coord" (coordinate input channels) and a head, in that
#: order -> the base's filters.
ARCHITECTURES: dict[str, tuple[int, int]] = {
    f"{base}{coord}{head}": widths
    for base, widths in BASE_ARCHITECTURES.items()
    for coord in ("", "_coord") for head in HEADS
}
#: Largest offset vote of a "_spatial_offset" cell, in u and in v.
OFFSET_RANGE = 0.1
#: Channels a "_coord" network adds to its input.
COORD_CHANNELS = 2
#: Hidden channels of the context scorer of a "_spatial_offset_context" head.
CONTEXT_HIDDEN = 32
#: Stride of the conv3 map relative to the cortical image (the spatial head scores its cells).
CONV3_STRIDE = 2
#: Score given to cells no retinal node covers (the black corners of the cortex): never chosen.
UNCOVERED_SCORE = -1e4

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
        self.coord = "_coord" in architecture
        self.spatial = "_spatial" in architecture
        self.votes = "_offset" in architecture
        self.context = architecture.endswith("_context")
        self.conv1, self.bn1 = _conv_bn(3 + COORD_CHANNELS * self.coord, width)
        self.conv2 = ResidualBlock(width, width)
        self.conv3 = ResidualBlock(width, width3, stride=CONV3_STRIDE)
        self.pool = nn.AdaptiveAvgPool2d(1)
        if self.spatial:
            # zero scores at first: a uniform map, (u, v) the mean position (the image centre)
            self.score = nn.Conv2d(width3, 1, 1)
            nn.init.zeros_(self.score.weight)
            nn.init.zeros_(self.score.bias)
            # u, v, covered of every cortical pixel; sized by set_positions or the loaded weights
            self.register_buffer("positions", torch.zeros(3, 0, 0))
            if self.votes:  # zero votes at first: the plain soft-argmax
                self.offset = nn.Conv2d(width3, 2, 1)
                nn.init.zeros_(self.offset.weight)
                nn.init.zeros_(self.offset.bias)
            if self.context:  # a zero last layer at first: the votes head
                self.context_hidden = nn.Conv2d(2 * width3, CONTEXT_HIDDEN, 1)
                self.context_score = nn.Conv2d(CONTEXT_HIDDEN, 1, 1)
                nn.init.zeros_(self.context_score.weight)
                nn.init.zeros_(self.context_score.bias)
        else:
            self.fc = nn.Linear(width3, 2)
        # Input normalisation (raw 0-255 pixels -> zero mean, unit std per channel).
        self.register_buffer("mean", torch.full((3,), 127.5))
        self.register_buffer("std", torch.full((3,), 127.5))

    def set_normalisation(self, mean: Sequence[float], std: Sequence[float]) -> None:
        """Set the per-channel mean and std (of raw 0-255 pixel values) the input is scaled by."""
        self.mean.copy_(torch.as_tensor(np.asarray(mean, dtype=np.float32)))
        self.std.copy_(torch.as_tensor(np.maximum(np.asarray(std, dtype=np.float32), 1e-3)))

    def set_positions(self, positions: np.ndarray | torch.Tensor) -> None:
        """Set the camera-image (u, v) and coverage of every cortical pixel, (3, Hc, Wc)
        (``vision/positions.py``), that a spatial head reads its output from."""
        if not self.spatial:
            raise ValueError(f"{self.architecture} has no spatial head (no positions to set)")
        grid = torch.as_tensor(np.asarray(positions, dtype=np.float32))
        if grid.ndim != 3 or grid.shape[0] != 3:
            raise ValueError(f"positions must be (3, Hc, Wc), got {tuple(grid.shape)}")
        self.positions = grid.to(self.mean.device)

    def _load_from_state_dict(self, state_dict, prefix, *args, **kwargs):  # noqa: ANN001
        # the positions buffer takes the saved cortical size (a fresh model's is empty)
        saved = state_dict.get(prefix + "positions")
        if self.spatial and saved is not None:
            self.positions = torch.empty_like(saved, device=self.mean.device)
        super()._load_from_state_dict(state_dict, prefix, *args, **kwargs)

    def _normalise(self, x: torch.Tensor) -> torch.Tensor:
        if x.ndim != 4 or x.shape[1] != 3:
            raise ValueError(f"expected input of shape (B, 3, H, W), got {tuple(x.shape)}")
        x = x.to(self.mean.dtype)
        return (x - self.mean.view(1, 3, 1, 1)) / self.std.view(1, 3, 1, 1)

    def feature_map(self, x: torch.Tensor) -> torch.Tensor:
        """The conv3 map, (B, feature_dim, ceil(H / 2), ceil(W / 2))."""
        x = self._normalise(x)
        if self.coord:
            x = with_coordinates(x)
        out = torch.relu(self.bn1(self.conv1(x)))
        return self.conv3(self.conv2(out))

    def features(self, x: torch.Tensor) -> torch.Tensor:
        """The globally pooled feature vector, (B, feature_dim)."""
        return torch.flatten(self.pool(self.feature_map(x)), 1)

    def _cell_positions(self, height: int, width: int) -> torch.Tensor:
        """(3, h, w) u, v, covered at the conv3 cells' centres (every second cortical pixel)."""
        if self.positions.numel() == 0:
            raise ValueError(f"{self.architecture}: set_positions was never called")
        cells = self.positions[:, ::CONV3_STRIDE, ::CONV3_STRIDE]
        if tuple(cells.shape[1:]) != (height, width):
            hc, wc = self.positions.shape[1:]
            raise ValueError(
                f"{self.architecture}: expects cortical images of {hc}x{wc} (its positions), the "
                f"input gives a {height}x{width} conv3 map"
            )
        return cells

    def context_scores(self, fmap: torch.Tensor) -> torch.Tensor:
        """A "_context" head's added score of every cell, (B, 1, h, w): an MLP of the cell's
        features beside the whole image's pooled features."""
        pooled = self.pool(fmap).expand(-1, -1, *fmap.shape[2:])
        return self.context_score(torch.relu(self.context_hidden(torch.cat([fmap, pooled], 1))))

    def _probabilities(self, fmap: torch.Tensor) -> torch.Tensor:
        b, _, h, w = fmap.shape
        covered = self._cell_positions(h, w)[2].reshape(1, h * w) > 0.5
        scores = self.score(fmap)
        if self.context:
            scores = scores + self.context_scores(fmap)
        scores = scores.float().reshape(b, h * w)
        scores = scores.masked_fill(~covered, UNCOVERED_SCORE)
        return torch.softmax(scores, dim=1)

    def heatmap(self, x: torch.Tensor) -> torch.Tensor:
        """The spatial head's probability over the conv3 cells, (B, h, w), float32."""
        fmap = self.feature_map(x)
        return self._probabilities(fmap).reshape(fmap.shape[0], *fmap.shape[2:])

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Predicted (u, v) in [-1, 1] (a spatial head: within its cells' range), (B, 2)."""
        if not self.spatial:
            return torch.tanh(self.fc(self.features(x)))
        fmap = self.feature_map(x)
        b, _, h, w = fmap.shape
        probs = self._probabilities(fmap)                                  # (B, h * w)
        uv = probs @ self._cell_positions(h, w)[:2].reshape(2, h * w).T    # (B, 2)
        if self.votes:
            votes = OFFSET_RANGE * torch.tanh(self.offset(fmap).float().reshape(b, 2, h * w))
            uv = uv + (votes * probs[:, None, :]).sum(dim=2)
        return uv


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
    """The network named ``architecture`` (one of :data:`ARCHITECTURES`; a spatial one still
    needs :meth:`~CorticalResNet.set_positions` before it runs)."""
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
