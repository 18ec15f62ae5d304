"""The retina as a ``torch.nn.Module``, for use as the first layer of a network."""

from __future__ import annotations

import torch

from retinakit.retina.retina import Retina


class RetinaModule(torch.nn.Module):
    """Images ``(B, H, W, C)`` (uint8 or float, channel-last) -> cortical images.

    ``output="cortical"`` gives ``(B, C, Hc, Wc)`` float32 (channel-first, ready for a conv
    net), ``"samples"`` gives ``(B, N, C)``. The retina has no trainable parameters; its sparse
    matrices follow the module's device through ``.to(device)``.
    """

    def __init__(
        self, retina: Retina, output: str = "cortical", channels_first: bool = True
    ) -> None:
        super().__init__()
        if output not in ("cortical", "samples"):
            raise ValueError(f"output must be 'cortical' or 'samples', got {output!r}")
        self.retina = retina
        self.output = output
        self.channels_first = channels_first
        # A buffer that only tracks the device the module was moved to.
        self.register_buffer("_device_marker", torch.zeros(0), persistent=False)

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        self.retina.to(self._device_marker.device)
        if self.output == "samples":
            return self.retina.sample(images)
        out = self.retina.to_cortical(images)
        if self.channels_first:
            out = out.permute(0, 3, 1, 2) if out.ndim == 4 else out.permute(2, 0, 1)
        return out

    def extra_repr(self) -> str:
        return f"{self.retina!r}, output={self.output!r}"
