"""``retinakit export``: TorchScript / ONNX exports with a model card, checked against PyTorch."""

from __future__ import annotations

from pathlib import Path

import typer

from retinakit_cli.app import handle_errors, out_console
from retinakit_cli.output_options import force_option, on_existing


@handle_errors
def export(
    artifact: Path = typer.Argument(..., help="A vision_model or agent artifact."),
    format: str = typer.Option(
        "torchscript", "--format", "-f",
        help="torchscript, onnx, or sb3 (agents: SB3's own zip + vecnormalize.pkl).",
    ),
    out: Path = typer.Option(
        Path("exported"), "--out", "-o", help="Folder for the export and its card."
    ),
    output: str = typer.Option("uv", help="Vision models: 'uv' (position) or 'features'."),
    with_retina: bool = typer.Option(
        False, "--with-retina", help="Vision models: camera image in (the retina in front)."
    ),
    tolerance: float = typer.Option(1e-4, help="Largest accepted difference to PyTorch."),
    force: bool = force_option(),
) -> None:
    """Export a model for use outside retinakit, and write its model card next to it.

    A vision model becomes cortical image -> (u, v) or features (camera image -> ... with
    --with-retina); an agent becomes state -> action with its state normaliser folded in. The
    export is run against the PyTorch model on sample inputs first; the largest difference is
    printed, and nothing is written if it exceeds --tolerance. --format sb3 writes a dynamics
    agent as stable-baselines3 saves it (`stable_baselines3.DDPG.load`, TD3, SAC: no retinakit
    import needed for the policy) with its state statistics in vecnormalize.pkl
    (`VecNormalize.load`) and the registered environment's kwargs in env_kwargs.json.
    """
    from retinakit.zoo.export import ExportConfig, export_model

    cfg = ExportConfig(
        artifact=str(artifact),
        format=format,
        out=str(out),
        output=output,
        with_retina=with_retina,
        tolerance=tolerance,
    )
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
    app.command("export")(export)
