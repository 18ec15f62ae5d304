"""``retinakit bench artifacts``: image streaming rate per lossless compression."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.table import Table

from retinakit_cli.app import bench_app, bench_json_option, handle_errors, out_console, save_bench
from retinakit_cli.stage_options import register_stage


@handle_errors
def bench_artifacts(
    n: int = typer.Option(24, "--n", min=1, help="Frames written and read per setting."),
    width: int = typer.Option(1280, help="Frame width (synthetic frames)."),
    height: int = typer.Option(800, help="Frame height (synthetic frames)."),
    images: Path = typer.Option(None, help="Use the first frames of this images artifact instead."),
    json_out: Path = bench_json_option(),
) -> None:
    """Write/read images per second and compression ratio of gzip levels and lzf.

    Example: `retinakit bench artifacts --json -`
    """
    from retinakit.benchmarks.artifacts import (
        DEFAULT_SETTINGS,
        bench_compression,
        frames_from_artifact,
        synthetic_frames,
    )
    from retinakit.benchmarks.record import machine_state

    options = {"n": n, "width": width, "height": height, "images": images}
    machine = machine_state()
    frames = frames_from_artifact(images, n) if images else synthetic_frames(n, height, width)
    source = str(images) if images else "synthetic camera-like frames"
    table = Table(title=f"{len(frames)} frames {frames.shape[2]}x{frames.shape[1]} ({source})")
    for col in ("compression", "write img/s", "read img/s", "ratio"):
        table.add_column(col, justify="right")
    results = bench_compression(frames, DEFAULT_SETTINGS)
    for r in results:
        table.add_row(
            r.compression,
            f"{r.write_images_per_s:.1f}",
            f"{r.read_images_per_s:.1f}",
            f"{r.ratio:.2f}",
        )
    if str(json_out) != "-":
        out_console.print(table)
    save_bench(json_out, "artifacts", {"source": source, "rows": results}, options, machine)


def register(app: typer.Typer) -> None:
    register_stage(bench_app, "artifacts", bench_artifacts)
