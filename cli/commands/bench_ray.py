"""``retinakit bench ray``: collect images/s on the local backend and on a Ray cluster."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.table import Table

from retinakit.config import require
from retinakit_cli.app import bench_app, bench_json_option, handle_errors, out_console, save_bench
from retinakit_cli.backend_options import ray_address_option
from retinakit_cli.stage_options import register_stage


@handle_errors
def bench_ray(
    n: int = typer.Option(60, "--n", min=1, help="Images per timed collect."),
    width: int = typer.Option(1280, "--width", help="Image width, pixels."),
    height: int = typer.Option(800, "--height", help="Image height, pixels."),
    workers: int = typer.Option(2, "--workers", "-w", min=1,
                                help="Local worker processes, and as many Ray workers."),
    rounds: int = typer.Option(2, "--rounds", min=1,
                               help="Timed rounds per backend, alternating."),
    renderer: str = typer.Option("auto", "--renderer", help="egl, tiny or auto."),
    ray_address: str = ray_address_option(),
    scaling: str = typer.Option(
        None, "--scaling", help="Also the Ray rate for these n (comma list, e.g. 1000,10000) "
        "at --scaling-size.", show_default=False),
    scaling_size: str = typer.Option("64x40", "--scaling-size",
                                     help="Image size WxH of the --scaling runs."),
    json_out: Path = bench_json_option(),
) -> None:
    """Collect images/s with local worker processes and with as many Ray workers, in the same
    run (warmed up, alternating rounds), and their ratio; optionally the Ray rate for growing n.

    Example: `retinakit bench ray --n 60 --workers 2 --width 320 --height 200`
    """
    from retinakit.benchmarks.backends import bench_backends
    from retinakit.benchmarks.record import machine_state

    counts: tuple[int, ...] = ()
    if scaling:
        try:
            counts = tuple(int(v) for v in scaling.split(",") if v.strip())
        except ValueError:
            counts = ()
        require(bool(counts) and min(counts) > 0,
                f"--scaling: expected a comma list of n such as 1000,10000, found {scaling!r}")
    parts = scaling_size.lower().split("x")
    require(len(parts) == 2 and all(p.isdigit() for p in parts),
            f"--scaling-size: expected WxH such as 64x40, found {scaling_size!r}")
    options = {"n": n, "width": width, "height": height, "workers": workers, "rounds": rounds,
               "renderer": renderer, "ray_address": ray_address, "scaling": list(counts),
               "scaling_size": scaling_size}
    machine = machine_state()
    results = bench_backends(n=n, width=width, height=height, workers=workers, rounds=rounds,
                             renderer=renderer, address=ray_address, scaling=counts,
                             scaling_width=int(parts[0]), scaling_height=int(parts[1]))
    save_bench(json_out, "ray", {"rows": results}, options, machine)
    if str(json_out) == "-":
        return
    table = Table(title="collect: local processes vs Ray workers (same run)")
    for col in ("measure", "steady img/s", "img/s incl. start-up", "detail"):
        table.add_column(col)
    for r in results:
        if r.backend == "ratio":
            table.add_row(r.name, f"{r.steady:.2f}x", f"{r.total:.2f}x", r.detail)
        else:
            table.add_row(r.name, f"{r.steady:,.2f}", f"{r.total:,.2f}", r.detail)
    out_console.print(table)


def register(app: typer.Typer) -> None:
    register_stage(bench_app, "ray", bench_ray, common=("n", "width", "height", "workers"))
