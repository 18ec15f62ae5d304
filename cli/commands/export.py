"""``retinakit export``: TorchScript / ONNX exports with a model card, checked against PyTorch."""

from __future__ import annotations

from pathlib import Path

import typer

from retinakit.config import require
from retinakit_cli.app import handle_errors, out_console
from retinakit_cli.output_options import force_option, on_existing
from retinakit_cli.stage_options import (
    config_option,
    field_option,
    print_config_option,
    print_stage,
    register_stage,
    resolve_config,
)

CHECK_PANEL = "Checking the export"


_C = "retinakit.zoo.export:ExportConfig"


@handle_errors
def export(
    ctx: typer.Context,
    artifact: Path = typer.Argument(None, help="A vision_model or agent artifact.",
                                    show_default=False),
    format: str = field_option(
        _C, "format", "--format", "-f",
        help="torchscript, onnx, or sb3 (agents: SB3's own zip + vecnormalize.pkl).",
    ),
    out: Path = field_option(_C, "out", "--out", "-o", path=True,
                             help="Folder for the export and its card."),
    output: str = field_option(_C, "output", "--output",
                               help="Vision models: 'uv' (position) or 'features'."),
    with_retina: bool = field_option(
        _C, "with_retina", "--with-retina",
        help="Vision models: camera image in (the retina in front)."),
    config: Path = config_option(),
    print_config: bool = print_config_option(),
    tolerance: float = field_option(_C, "tolerance", "--tolerance", rich_help_panel=CHECK_PANEL,
                                    help="Largest accepted difference to PyTorch."),
    force: bool = force_option(),
) -> None:
    """Export a model for use outside retinakit, and write its model card next to it.

    Example: `retinakit export model_cards/resnet64_retina/resnet64_retina.h5 --format onnx`
    \f
    A vision model becomes cortical image -> (u, v) or features (camera image -> ... with
    --with-retina); an agent becomes state -> action with its state normaliser folded in. The
    export is run against the PyTorch model on sample inputs first; the largest difference is
    printed, and nothing is written if it exceeds --tolerance. --format sb3 writes a dynamics
    agent as stable-baselines3 saves it (`stable_baselines3.DDPG.load`, TD3, SAC: no retinakit
    import needed for the policy) with its state statistics in vecnormalize.pkl
    (`VecNormalize.load`) and the registered environment's kwargs in env_kwargs.json.
    """
    from retinakit.zoo.export import ExportConfig, export_model

    flags = dict(artifact="" if artifact is None else str(artifact), format=format,
                 out=str(out), output=output, with_retina=with_retina, tolerance=tolerance)
    cfg, _ = resolve_config(ctx, ExportConfig, "export", flags, config_file=config)
    if print_config:
        print_stage("export", cfg)
        return
    require(bool(cfg.artifact), "export: missing ARTIFACT (give it on the command line, or as "
                                "artifact: in --config)")
    result = export_model(cfg, on_existing=on_existing(force=force))
    out_console.print(
        f"wrote {result.path} (input {tuple(result.input_shape)} -> output "
        f"{tuple(result.output_shape)}); max |difference| to PyTorch: {result.max_abs_diff:.3g}"
    )
    if result.trained_precision_diff is not None:
        out_console.print(
            "note: trained in bf16, exported in fp32: max |difference| to its bf16 inference "
            f"{result.trained_precision_diff:.3g} on the sample (retinakit runs it in bf16)"
        )
    for extra in result.extras:
        out_console.print(f"wrote {extra}")
    out_console.print(f"wrote {result.card}")


def register(app: typer.Typer) -> None:
    register_stage(app, "export", export)
