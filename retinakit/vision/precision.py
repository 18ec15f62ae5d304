"""The numerics a network runs in: fp32, or bf16 autocast, and bf16 on CPUs without bf16 units.

A network trained with ``--precision bf16`` is run in bf16 too (its batch-norm statistics were
learnt on bf16 activations; in fp32 it is off by ~0.01 more). On a CPU with AVX512-BF16 or AMX
that is fast. On one without (AVX2 only: many AMD EPYC and older Intel machines), oneDNN's bf16
convolutions fall back to slow kernels: ResNet64 inference at 18 img/s in bf16 against 97 in
fp32 (``retinakit bench vision``, AMD EPYC, AVX2). There, inference runs the same numbers
through fp32 kernels instead (:class:`Bf16ByFp32Kernels`): every operation bf16 autocast lowers
(convolution, linear, matmul) gets its inputs rounded to bf16, is computed in fp32 and its
output rounded to bf16, as the bf16 kernels do (fp32 accumulation, one rounding at the end);
all else runs on those bf16 tensors as under autocast. The two differ only by the order of
fp32 sums, which moves a bf16 rounding now and then. Measured on that machine, the zoo's
any-object ResNet64 on 32 cortical images, one thread: 0.57 s against 12.2 s for torch's bf16
autocast, (u, v) within 3e-5 of it (mean 9e-7; fp32 kernels on fp32 values: 1.2e-3, mean
4e-4). Training keeps torch's autocast, whose backward passes this does not reproduce.
"""

from __future__ import annotations

from typing import Any

import torch
import torch.nn.functional as F
from torch.overrides import TorchFunctionMode
from torch.utils._pytree import tree_map

#: Numerics a network is trained (and then run) in: "fp32", or "bf16" (bfloat16 autocast).
PRECISIONS = ("fp32", "bf16")


def native_bf16(device: torch.device) -> bool:
    """Whether bf16 matrix kernels run at speed on ``device``: CUDA, or a CPU with AVX512-BF16
    or AMX."""
    if device.type != "cpu":
        return True
    return bool(torch.cpu._is_avx512_bf16_supported() or torch.cpu._is_amx_tile_supported())


def _round_to_bf16(value: Any) -> Any:
    if isinstance(value, torch.Tensor) and value.is_floating_point():
        return value.to(torch.bfloat16).float()
    return value


class Bf16ByFp32Kernels(TorchFunctionMode):
    """bf16 autocast's inference numerics on fp32 kernels (see the module docstring)."""

    #: The operations CPU autocast runs in bf16 that these networks use.
    LOWERED = frozenset({F.conv2d, F.linear, torch.matmul, torch.Tensor.matmul, torch.mm,
                         torch.bmm, torch.addmm})

    def __torch_function__(self, func, types, args=(), kwargs=None):
        kwargs = kwargs or {}
        if func not in self.LOWERED:
            return func(*args, **kwargs)
        out = func(*tree_map(_round_to_bf16, args), **tree_map(_round_to_bf16, kwargs))
        return out.to(torch.bfloat16)


def autocast(device: torch.device, precision: str, *, inference: bool = False):
    """The context that runs a network in ``precision`` ("bf16": bfloat16 mixed precision;
    "fp32": as it is). ``inference``: on a CPU without bf16 units, bf16 by fp32 kernels
    (:class:`Bf16ByFp32Kernels`, ~5x faster there, the same numbers within rounding)."""
    if precision == "bf16" and inference and not native_bf16(device):
        return Bf16ByFp32Kernels()
    return torch.autocast(device.type, dtype=torch.bfloat16, enabled=precision == "bf16")
