"""``retinakit convert``: camera images -> cortical images (or the plain downscale baseline)."""

from __future__ import annotations

from pathlib import Path

import typer

from retinakit.config import require
from retinakit_cli.app import handle_errors, out_console
from retinakit_cli.backend_options import (
    backend_option,
    make_backend,
    ray_address_option,
    task_cpus_option,
)
from retinakit_cli.output_options import force_option, on_existing, restart_option, resume_option
from retinakit_cli.panels import BASELINE_PANEL
from retinakit_cli.stage_options import (
    RUNTIME_PANEL,
    config_option,
    field_option,
    like_layer,
    like_option,
    print_config_option,
    print_stage,
    register_stage,
    resolve_config,
    retina_layer,
)

_C = "retinakit.data.convert:ConvertConfig"


def _parse_size(text: str | None) -> tuple[int, int] | None:
    if text is None:
        return None
    parts = text.lower().split("x")
    require(len(parts) == 2 and all(p.strip().isdigit() for p in parts),
            f"--size: expected WxH such as 328x172, found {text!r}")
    return int(parts[0]), int(parts[1])


@handle_errors
def convert_command(
    ctx: typer.Context,
    images: Path = typer.Argument(None, help="The images artifact (from `retinakit collect`).",
                                  show_default=False),
    retina: Path = field_option(_C, "retina", "--retina", show_default=False,
                                help="A retina artifact, or a vision model (its own retina)."),
    out: Path = typer.Option(Path("cortical.h5"), "--out", "-o",
                             help="Cortical artifact to write."),
    scale: float = field_option(_C, "scale", "--scale",
                                help="Cortical image size factor (0.7: the paper's 30% "
                                     "downscale; the zoo's 8k models: 0.35)."),
    like: Path = like_option("retina and cortical scale (with --downscale: the cortical size)"),
    config: Path = config_option(),
    print_config: bool = print_config_option(),
    downscale: bool = typer.Option(
        False, "--downscale", rich_help_panel=BASELINE_PANEL,
        help="Plain resizing (INTER_AREA) to --size or --like's cortical size."),
    crop: bool = typer.Option(
        False, "--crop", rich_help_panel=BASELINE_PANEL,
        help="The frame's centre window of that size at full resolution (the fovea alone)."),
    size: str = typer.Option(None, "--size", rich_help_panel=BASELINE_PANEL,
                             help="With --downscale or --crop: size WxH."),
    batch_size: int = field_option(_C, "batch_size", "--batch-size", min=1,
                                   rich_help_panel=RUNTIME_PANEL),
    device: str = field_option(_C, "device", "--device", rich_help_panel=RUNTIME_PANEL),
    resume: bool = resume_option(),
    restart: bool = restart_option(),
    force: bool = force_option(),
    backend: str = backend_option(),
    ray_address: str = ray_address_option(),
    workers: int = typer.Option(None, "--workers", "-w", rich_help_panel=RUNTIME_PANEL,
                                help="With --backend ray: workers (default: one per free CPU).",
                                show_default=False),
    task_cpus: float = task_cpus_option(),
) -> None:
    """Convert an images artifact into a cortical artifact, streamed in batches.

    Example: `retinakit convert images.h5 --like model_cards/resnet64_retina/resnet64_retina.h5`
    \f
    With --retina: every image through the retina (labels copied; parents: images + retina).
    With --downscale --like CORTICAL.h5 (or --size WxH): the same pixel budget by plain resizing,
    the baseline that shows what the retina buys; --crop: the same budget as the centre window at
    full resolution (the fovea alone). Interrupted runs continue with --resume.
    --backend ray transforms row ranges on a Ray cluster (the retina sent once); same file.
    """
    from retinakit.data.convert import ConvertConfig, convert

    require(not (downscale and crop), "--downscale and --crop: give one front end, not both")
    plain = "downscale" if downscale else "crop" if crop else None
    taken = {**retina_layer(retina), **like_layer(like)}  # --retina MODEL: its scale too
    if plain:  # the cortical size of what it is like, not its retina
        from retinakit.artifacts import read_info

        cortical = like is not None and read_info(like).kind == "cortical"
        taken = {"like": str(like)} if cortical else {"size": taken.get("size")}
        taken = {k: v for k, v in taken.items() if v is not None}
    else:
        taken.pop("size", None)
    flags = dict(images=None if images is None else str(images), out=str(out),
                 retina=str(retina) if retina else None,
                 transform=plain or "retina", scale=scale,
                 size=_parse_size(size), batch_size=batch_size, device=device)
    cfg, _ = resolve_config(ctx, ConvertConfig, "convert", flags, config_file=config,
                            like=taken, params={"transform": "crop" if crop else "downscale"})
    if print_config:
        print_stage("convert", cfg)
        return
    runner = make_backend(backend, ray_address, workers=workers, cpus=task_cpus)
    path = convert(cfg, on_existing=on_existing(resume, restart, force), backend=runner)
    out_console.print(f"wrote {path}")


def register(app: typer.Typer) -> None:
    register_stage(app, "convert", convert_command)
