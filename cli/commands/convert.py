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


def _parse_size(text: str | None) -> tuple[int, int] | None:
    if text is None:
        return None
    parts = text.lower().split("x")
    require(len(parts) == 2 and all(p.strip().isdigit() for p in parts),
            f"--size: expected WxH such as 328x172, found {text!r}")
    return int(parts[0]), int(parts[1])


@handle_errors
def convert_command(
    images: Path = typer.Argument(..., help="The images artifact (from `retinakit collect`)."),
    retina: Path = typer.Option(
        None, "--retina", help="The retina artifact (retinakit retina build)."
    ),
    out: Path = typer.Option(
        Path("cortical.h5"), "--out", "-o", help="Cortical artifact to write."
    ),
    scale: float = typer.Option(
        0.7, help="Cortical image size factor (0.7: the paper's 30% downscale)."
    ),
    downscale: bool = typer.Option(
        False, "--downscale", help="Baseline: resize the images (INTER_AREA) instead of the retina."
    ),
    like: Path = typer.Option(
        None, "--like", help="With --downscale: match this cortical artifact's size."
    ),
    size: str = typer.Option(None, "--size", help="With --downscale: target size WxH."),
    batch_size: int = typer.Option(8, min=1, help="Images per batch (memory ~ batch x image)."),
    device: str = typer.Option("cpu", help="cpu or cuda for the retina transform."),
    resume: bool = resume_option(),
    restart: bool = restart_option(),
    force: bool = force_option(),
    backend: str = backend_option(),
    ray_address: str = ray_address_option(),
    workers: int = typer.Option(None, "--workers", "-w",
                                help="With --backend ray: workers (default: one per free CPU).",
                                show_default=False),
    task_cpus: float = task_cpus_option(),
) -> None:
    """Convert an images artifact into a cortical artifact, streamed in batches.

    With --retina: every image through the retina (labels copied; parents: images + retina).
    With --downscale --like CORTICAL.h5 (or --size WxH): the same pixel budget by plain resizing,
    the baseline that shows what the retina buys. Interrupted runs continue with --resume.
    --backend ray transforms row ranges on a Ray cluster (the retina sent once); same file.
    """
    from retinakit.data.convert import ConvertConfig, convert

    cfg = ConvertConfig(
        images=str(images), out=str(out), retina=str(retina) if retina else None,
        transform="downscale" if downscale else "retina", scale=scale,
        size=_parse_size(size), like=str(like) if like else None, batch_size=batch_size,
        device=device,
    )
    runner = make_backend(backend, ray_address, workers=workers, cpus=task_cpus)
    path = convert(cfg, on_existing=on_existing(resume, restart, force), backend=runner)
    out_console.print(f"wrote {path}")


def register(app: typer.Typer) -> None:
    app.command("convert")(convert_command)
