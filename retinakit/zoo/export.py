"""Export a vision model or an agent's actor to TorchScript or ONNX (or an agent to SB3's own zip,
:mod:`retinakit.zoo.sb3`), checked before writing.

- ``vision_model``: the network on cortical images (uint8 ``(B, Hc, Wc, 3)`` in, ``(B, 2)`` (u, v)
  or ``(B, feature_dim)`` features out); with ``with_retina`` the retina goes in front, so the
  exported module takes camera images (uint8 ``(B, H, W, 3)``).
- ``agent``: the actor with the state normaliser folded in (raw state in, action in [-1, 1] out).

The exported file is loaded back and run on sample inputs next to the PyTorch model; the export is
refused (nothing written) when the outputs differ by more than ``tolerance``. A model card is
written next to it.
"""

from __future__ import annotations

import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch import nn

from retinakit.artifacts import OnExisting, read_info
from retinakit.config import require
from retinakit.errors import ArtifactError, ConfigError
from retinakit.integrity import require_finite
from retinakit.vision.precision import autocast
from retinakit.zoo.cards import model_card

FORMATS = ("torchscript", "onnx", "sb3")
_SUFFIX = {"torchscript": ".pt", "onnx": ".onnx"}


@dataclass
class ExportConfig:
    """Options of ``retinakit export``."""

    artifact: str = ""
    """The ``vision_model`` or ``agent`` artifact to export."""
    format: str = "torchscript"
    """``torchscript``, ``onnx`` or (agents) ``sb3``: SB3's zip with ``vecnormalize.pkl``."""
    out: str = "exported"
    """Folder to write the exported model and its card into."""
    output: str = "uv"
    """Vision models: ``uv`` (the position) or ``features`` (the pooled vector)."""
    with_retina: bool = False
    """Vision models: put the retina in front (camera images in)."""
    batch: int = 4
    """Sample batch used to check the export."""
    tolerance: float = 1e-4
    """Largest absolute difference to the PyTorch model that is accepted."""
    seed: int = 0
    """Seed of the sample inputs."""


@dataclass
class ExportResult:
    """What was written and how closely it matches PyTorch."""

    path: Path
    card: Path
    max_abs_diff: float
    input_shape: tuple[int, ...]
    output_shape: tuple[int, ...]
    trained_precision_diff: float | None = None
    """For a model trained in bf16: max |difference| of the (fp32) export to its bf16 inference
    on the sample (the export computes in fp32, which shifts such a model's outputs a little)."""
    extras: tuple[Path, ...] = ()
    """Files written beside the export (sb3: ``vecnormalize.pkl``, ``env_kwargs.json``)."""


def user_permissions(path: str | os.PathLike) -> None:
    """Give ``path`` the mode a plain ``open`` would (0666 less the umask, usually 0644): a file
    made by ``tempfile.mkstemp`` (or a writer that uses it) is 0600, private to its owner."""
    mask = os.umask(0)
    os.umask(mask)
    os.chmod(path, 0o666 & ~mask)


def _segment_sum(values: torch.Tensor, rows: torch.Tensor, n: int) -> torch.Tensor:
    """``out[:, r] = sum of values[:, k] over k with rows[k] == r`` for ``(B, nnz, C)`` values.

    ``scatter_add`` with the row index spelt out to the values' shape: ONNX's ScatterElements
    with ``reduction="add"`` (opset 16+), which sums repeated rows. ``index_add`` exports as a
    ScatterElements without a reduction, so repeated rows overwrite each other (the export
    differed from PyTorch by 0.16 and was refused)."""
    index = rows.view(1, -1, 1).expand(values.shape[0], -1, values.shape[2])
    out = torch.zeros(values.shape[0], n, values.shape[2], dtype=values.dtype)
    return out.scatter_add(1, index, values)


class TraceableRetina(nn.Module):
    """The retina's image -> cortical image transform in plain gather / scatter-add ops.

    :class:`~retinakit.retina.Retina` runs its sparse products through OpenCV and torch's CSR
    kernels, which tracing cannot follow; this holds the same two matrices (sampling over the
    lens box, then the cortical splat) as COO buffers, so TorchScript and ONNX (Gather and
    ScatterElements-add, checked against onnxruntime) can carry them.
    Output: float32 ``(B, Hc, Wc, C)`` rounded and clipped to 0..255 like the uint8 cortical
    images the network was trained on.
    """

    def __init__(self, retina) -> None:
        super().__init__()
        sampling = retina.sampling_matrix.tocoo()
        cortex = retina.cortex.matrix.tocoo()
        for name, mat in (("s", sampling), ("c", cortex)):
            self.register_buffer(f"{name}_rows", torch.from_numpy(mat.row.astype(np.int64)))
            self.register_buffer(f"{name}_cols", torch.from_numpy(mat.col.astype(np.int64)))
            self.register_buffer(f"{name}_vals", torch.from_numpy(mat.data.astype(np.float32)))
        self.box = tuple(int(b) for b in retina.box)
        self.n_nodes = int(retina.n_nodes)
        self.cortical_shape = tuple(int(s) for s in retina.cortical_shape)

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        x0, y0, x1, y1 = self.box
        crop = images[:, y0:y1, x0:x1, :].to(torch.float32)
        b, c = crop.shape[0], crop.shape[3]
        pixels = crop.reshape(b, -1, c)
        weighted = pixels.index_select(1, self.s_cols) * self.s_vals.view(1, -1, 1)
        nodes = _segment_sum(weighted, self.s_rows, self.n_nodes)
        hc, wc = self.cortical_shape
        splat = nodes.index_select(1, self.c_cols) * self.c_vals.view(1, -1, 1)
        cortex = _segment_sum(splat, self.c_rows, hc * wc)
        return cortex.clamp(0, 255).round().reshape(b, hc, wc, c)


class _VisionHead(nn.Module):
    """Channel-last uint8 images -> (u, v) or features, optionally through the retina first."""

    def __init__(self, net: nn.Module, features: bool, retina: nn.Module | None) -> None:
        super().__init__()
        self.net = net
        self.features = features
        self.retina = retina

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        x = images
        if self.retina is not None:
            x = self.retina(x)  # camera image -> cortical image, float, channel-last
        x = x.permute(0, 3, 1, 2)
        return self.net.features(x) if self.features else self.net(x)


def _vision_module(cfg: ExportConfig) -> tuple[nn.Module, torch.Tensor]:
    from retinakit.vision import load

    model = load(cfg.artifact)
    require(
        cfg.output in ("uv", "features"), f"--output must be uv or features, found {cfg.output!r}"
    )
    rng = np.random.default_rng(cfg.seed)
    retina = None
    if cfg.with_retina:
        require(
            model.transform == "retina",
            f"{cfg.artifact}: --with-retina needs a model trained on retina images, this one "
            f"was trained on '{model.transform}' images",
        )
        from retinakit.vision.api import model_retina

        scale = model.cortical_scale or model.cortical_config.get("scale")
        base = model_retina(model)
        retina = TraceableRetina(base.with_cortical_scale(float(scale)) if scale else base)
        width, height = model.image_size
        sample = rng.integers(0, 256, (cfg.batch, height, width, 3), dtype=np.uint8)
    else:
        h, w = model.cortical_shape
        sample = rng.integers(0, 256, (cfg.batch, h, w, 3), dtype=np.uint8)
    module = _VisionHead(model.net.eval(), cfg.output == "features", retina).eval()
    return module, torch.from_numpy(sample)


def _agent_module(cfg: ExportConfig) -> tuple[nn.Module, torch.Tensor]:
    from retinakit.agent import actor_module

    module, state_dim = actor_module(cfg.artifact)
    rng = np.random.default_rng(cfg.seed)
    sample = rng.normal(0.0, 1.0, (cfg.batch, state_dim)).astype(np.float32)
    return module.eval(), torch.from_numpy(sample)


def _run_exported(fmt: str, path: Path, sample: torch.Tensor) -> np.ndarray:
    if fmt == "torchscript":
        loaded = torch.jit.load(str(path))
        with torch.no_grad():
            return loaded(sample).numpy()
    try:
        import onnxruntime as ort
    except ImportError:
        raise ConfigError(
            "checking an ONNX export needs onnxruntime: pip install onnxruntime"
        ) from None
    session = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    name = session.get_inputs()[0].name
    return session.run(None, {name: sample.numpy()})[0]


def _write(fmt: str, module: nn.Module, sample: torch.Tensor, path: Path) -> None:
    with torch.no_grad():
        if fmt == "torchscript":
            traced = torch.jit.trace(module, (sample,), check_trace=False)
            traced.save(str(path))
            return
        try:
            import onnx  # noqa: F401
        except ImportError:
            raise ConfigError("ONNX export needs the onnx package: pip install onnx") from None
        torch.onnx.export(
            module,
            (sample,),
            str(path),
            dynamo=False,
            input_names=["input"],
            output_names=["output"],
            dynamic_axes={"input": {0: "batch"}, "output": {0: "batch"}},
            opset_version=17,
        )


def _export_sb3(cfg: ExportConfig, kind: str) -> ExportResult:
    from retinakit.zoo.sb3 import export_sb3

    require(kind == "agent", f"{cfg.artifact}: --format sb3 exports agents, not a {kind}")
    require(not cfg.with_retina, "--with-retina applies to vision models, not agents")
    stem = Path(cfg.artifact).stem
    path, extras, diff, in_shape, out_shape = export_sb3(
        cfg.artifact, cfg.out, stem, batch=cfg.batch, seed=cfg.seed, tolerance=cfg.tolerance)
    card = Path(cfg.out) / (stem + ".md")
    model_card(cfg.artifact, name=stem, out=card)
    return ExportResult(path, card, diff, in_shape, out_shape, extras=tuple(extras))


def export_model(cfg: ExportConfig, *, on_existing: OnExisting | str = OnExisting.REFUSE
                 ) -> ExportResult:
    """Export, check against PyTorch on sample inputs, then write the file and its model card.
    An export that exists already is refused (before any work) unless ``on_existing`` is
    ``force``."""
    require(
        cfg.format in FORMATS, f"--format must be one of {', '.join(FORMATS)}, found {cfg.format!r}"
    )
    info = read_info(cfg.artifact, ("vision_model", "agent"))
    if cfg.format == "sb3":
        return _export_sb3(cfg, info.kind)
    out_dir = Path(cfg.out)
    stem = Path(cfg.artifact).stem + ("_retina" if cfg.with_retina else "")
    stem += "_features" if info.kind == "vision_model" and cfg.output == "features" else ""
    target = out_dir / (stem + _SUFFIX[cfg.format])
    if target.exists() and OnExisting(on_existing) is not OnExisting.FORCE:
        raise ArtifactError(f"{target} exists (an export of {cfg.artifact}): --force "
                            "replaces it and its card")
    if info.kind == "agent":
        require(not cfg.with_retina, "--with-retina applies to vision models, not agents")
        module, sample = _agent_module(cfg)
    else:
        module, sample = _vision_module(cfg)
    # Exports are for inference: frozen weights, so outputs are plain tensors.
    module.requires_grad_(False)
    with torch.no_grad():
        expected = module(sample).numpy()
    # a model whose outputs are NaN is not exported
    require_finite(expected, f"{cfg.artifact}: its outputs on the export's sample inputs")
    trained_diff = None
    if info.kind == "vision_model" and info.config.get("precision", "fp32") == "bf16":
        with torch.no_grad(), autocast(torch.device("cpu"), "bf16", inference=True):
            as_trained = module(sample).float().numpy()
        trained_diff = float(np.max(np.abs(as_trained - expected)))

    out_dir.mkdir(parents=True, exist_ok=True)
    # Write next to the target, check, then rename: a failed check leaves nothing behind.
    fd, tmp_name = tempfile.mkstemp(dir=out_dir, suffix=_SUFFIX[cfg.format] + ".partial")
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        _write(cfg.format, module, sample, tmp)
        got = _run_exported(cfg.format, tmp, sample)
        diff = (
            float(np.max(np.abs(got - expected))) if got.shape == expected.shape else float("inf")
        )
        require(
            diff <= cfg.tolerance,
            f"{cfg.format} export differs from PyTorch by {diff:.3g} (> tolerance "
            f"{cfg.tolerance:g}); nothing written",
        )
        user_permissions(tmp)
        os.replace(tmp, target)
    finally:
        tmp.unlink(missing_ok=True)
    card = out_dir / (stem + ".md")
    model_card(cfg.artifact, name=stem, out=card)
    return ExportResult(
        target, card, diff, tuple(sample.shape), tuple(expected.shape), trained_diff
    )
