"""``retinakit retina build | import | show | tessellate`` and ``retinakit bench retina``."""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path

import typer
from rich.table import Table

from retinakit.config import require
from retinakit_cli.app import bench_app, bench_json_option, handle_errors, out_console, save_bench
from retinakit_cli.output_options import force_option, on_existing
from retinakit_cli.stage_options import (
    config_option,
    field_option,
    like_layer,
    like_option,
    print_config_option,
    print_stage,
    register_stage,
    resolve_config,
)

LENS_PANEL = "Tessellation and fixation"

retina_app = typer.Typer(
    help=(
        "The software retina: build one from an SSNN tessellation (shipped 50k/8k, or "
        "generated), import a RetinaVision node table, draw it (the paper's Fig. 1 and 2)."
    ),
    no_args_is_help=True,
)


def _summary(path: Path, retina) -> None:
    w, h = retina.image_size
    hc, wc = retina.cortical_shape
    centres = retina.config.centres
    out_console.print(
        f"wrote {path}: {retina.n_nodes:,} nodes for {w}x{h} images, fixation "
        f"{retina.fixation_text}, {retina.nnz:,} weights, "
        f"cortical image {wc}x{hc} (scale {retina.config.cortical_scale:g})"
        + (f", {centres} centres" if centres else "")
    )


_BUILD = "retinakit.retina.build:RetinaBuildConfig"
_IMPORT = "retinakit.retina.build:RetinaImportConfig"


@handle_errors
def build(
    ctx: typer.Context,
    nodes: int = field_option(_BUILD, "nodes", "--nodes",
                              help="Number of receptive fields (the paper: 50000; the zoo's "
                                   "8k models: 8000)."),
    width: int = field_option(_BUILD, "width", "--width",
                              help="Width in px of the images to sample."),
    height: int = field_option(_BUILD, "height", "--height",
                               help="Height in px of the images to sample."),
    scale: float = field_option(_BUILD, "scale", "--scale",
                                help="Cortical image size factor stored with the retina."),
    out: Path = typer.Option(Path("retina.h5"), "--out", "-o", help="Retina artifact to write."),
    like: Path = like_option("image size, node count, lens and cortical scale"),
    config: Path = config_option(),
    print_config: bool = print_config_option(),
    seed: int = field_option(_BUILD, "seed", "--seed", rich_help_panel=LENS_PANEL,
                             help="Tessellation seed."),
    iterations: int = field_option(_BUILD, "iterations", "--iterations",
                                   rich_help_panel=LENS_PANEL,
                                   help="SSNN iterations if it has to be generated."),
    fixation_x: float = field_option(
        _BUILD, "fixation_x", "--fixation-x", rich_help_panel=LENS_PANEL,
        help="Fixation column in px (default: the geometric centre (W - 1) / 2)."),
    fixation_y: float = field_option(
        _BUILD, "fixation_y", "--fixation-y", rich_help_panel=LENS_PANEL,
        help="Fixation row in px (default: the geometric centre (H - 1) / 2)."),
    tessellation: Path = field_option(
        _BUILD, "tessellation", "--tessellation", rich_help_panel=LENS_PANEL,
        help="Use this tessellation file (.npy/.npz/.mat) instead of the SSNN."),
    lens_width: float = field_option(
        _BUILD, "lens_width", "--lens-width", rich_help_panel=LENS_PANEL,
        help="Scale the lens to this width in px (926: the paper's 50k lens) instead of "
        "the smallest central dist_5 = 1 px rule."),
    force: bool = force_option(),
) -> None:
    """Build a retina artifact for an image size.

    Example: `retinakit retina build --nodes 8000 --width 320 --height 200 --scale 0.35`
    \f
    Uses the shipped tessellation (datasets/tessellations/) when --nodes/--seed/--iterations
    match one (50000 or 8000 nodes, seed 0, 20000 iterations); otherwise generates the SSNN
    (deterministic by seed; 50k nodes take ~15-30 min). --like a zoo model builds the retina it
    carries again (its node count, image size, lens and cortical scale); `convert --retina
    MODEL` uses the carried one directly.

    Fixation: the geometric image centre ((W - 1) / 2, (H - 1) / 2), (639.5, 399.5) for
    1280x800: the lens is symmetric about the image. (`retina import` uses RetinaVision's
    integer centre (W // 2, H // 2).)
    """
    from retinakit.retina.build import RetinaBuildConfig, build_retina

    taken = like_layer(like, "width", "height", "nodes", "retina_seed", "lens_width", "scale")
    if "retina_seed" in taken:
        taken["seed"] = taken.pop("retina_seed")
    flags = dict(out=str(out), nodes=nodes, seed=seed, iterations=iterations, width=width,
                 height=height, fixation_x=fixation_x, fixation_y=fixation_y, scale=scale,
                 tessellation=str(tessellation) if tessellation else None,
                 lens_width=lens_width)
    cfg, _ = resolve_config(ctx, RetinaBuildConfig, "retina-build", flags, config_file=config,
                            like=taken)
    if print_config:
        print_stage("retina-build", cfg)
        return
    path, retina = build_retina(cfg, on_existing=on_existing(force=force))
    _summary(path, retina)


register_stage(retina_app, "build", build)


@handle_errors
def import_(
    ctx: typer.Context,
    file: Path = typer.Argument(
        None, show_default=False,
        help="RetinaVision ret50k_loc.pkl / 8k_loc.pkl (node table) or 50k_tessellation.mat."),
    width: int = field_option(_IMPORT, "width", "--width",
                              help="Width in px of the images to sample."),
    height: int = field_option(_IMPORT, "height", "--height",
                               help="Height in px of the images to sample."),
    scale: float = field_option(_IMPORT, "scale", "--scale",
                                help="Cortical image size factor stored with the retina."),
    out: Path = typer.Option(Path("retina.h5"), "--out", "-o", help="Retina artifact to write."),
    like: Path = like_option("image size and cortical scale"),
    config: Path = config_option(),
    print_config: bool = print_config_option(),
    fixation_x: float = field_option(
        _IMPORT, "fixation_x", "--fixation-x", rich_help_panel=LENS_PANEL,
        help="Fixation column in px (default: RetinaVision's W // 2)."),
    fixation_y: float = field_option(
        _IMPORT, "fixation_y", "--fixation-y", rich_help_panel=LENS_PANEL,
        help="Fixation row in px (default: RetinaVision's H // 2)."),
    centres: str = field_option(
        _IMPORT, "centres", "--centres", rich_help_panel=LENS_PANEL,
        help="Gaussian centres: subpixel (each node's true position, as RetinaVision's own "
        "kernels) or rounded (the table's rounded x, y)."),
    force: bool = force_option(),
) -> None:
    """Build a retina from RetinaVision data (pickles read with a numpy-arrays-only unpickler).

    Example: `retinakit retina import ret50k_loc.pkl --width 1280 --height 800 --out r.h5`
    \f
    A node table's sigma and width are used as is, each Gaussian centred at its node's sub-pixel
    position (--centres; recorded in the artifact), placed where RetinaVision's Retina.sample
    places the table: at the integer fixation (W // 2, H // 2), (640, 400) for 1280x800, so the
    import samples as RetinaVision does. (`retina build` fixates at the geometric centre,
    (639.5, 399.5): half a pixel moves every foveal kernel.)
    """
    from retinakit.retina.build import RetinaImportConfig, import_retina

    flags = dict(file=None if file is None else str(file), out=str(out), width=width,
                 height=height, fixation_x=fixation_x, fixation_y=fixation_y, scale=scale,
                 centres=centres)
    cfg, _ = resolve_config(ctx, RetinaImportConfig, "retina-import", flags, config_file=config,
                            like=like_layer(like, "width", "height", "scale"))
    if print_config:
        print_stage("retina-import", cfg)
        return
    path, retina = import_retina(cfg, on_existing=on_existing(force=force))
    _summary(path, retina)


register_stage(retina_app, "import", import_)


@handle_errors
def show(
    retina_file: Path = typer.Argument(..., help="A retina artifact."),
    image: Path = typer.Option(
        ..., "--image", help="An image (PNG/JPEG) or an images artifact (.h5); resized if needed."),
    index: int = typer.Option(0, help="With an images artifact: which frame to draw."),
    out: Path = typer.Option(Path("retina.png"), "--out", "-o", help="PNG to write."),
    scale: float = typer.Option(None, help="Cortical scale to draw (default: the retina's)."),
) -> None:
    """Draw the paper's Fig. 2 and a Fig. 1-style tessellation into one PNG.

    Example: `retinakit retina show retina.h5 --image photo.png --out fig2.png`
    \f
    Panels: the tessellation with receptive fields; C the input with the fixation and the lens;
    B the backprojected retinal image; A the cortical image.
    """
    from retinakit.retina.figures import figure_2, read_image
    from retinakit.retina.retina import Retina

    retina = Retina.load(retina_file)
    if scale is not None:
        require(scale > 0, f"--scale must be > 0, found {scale}")
        retina = retina.with_cortical_scale(scale)
    path = figure_2(retina, read_image(image, index), out)
    out_console.print(f"wrote {path}")


@handle_errors
def tessellate(
    nodes: int = typer.Option(50000, help="Number of nodes."),
    seed: int = typer.Option(0, help="Seed (same seed, same tessellation)."),
    iterations: int = typer.Option(20000, help="SSNN iterations."),
    out: Path = typer.Option(..., "--out", "-o", help="The .npy file to write (float32 N x 2)."),
) -> None:
    """Generate an SSNN tessellation (Balasuriya) and save it as .npy, with a progress bar.

    Example: `retinakit retina tessellate --nodes 8000 --out nodes.npy`
    """
    from retinakit.retina.tessellation import SSNNConfig, generate_ssnn, save_tessellation

    points = generate_ssnn(SSNNConfig(nodes=nodes, iterations=iterations, seed=seed),
                           show_progress=True)
    save_tessellation(out, points)
    out_console.print(f"wrote {out}: {len(points)} nodes")


def _finite(x: float) -> float | None:
    return x if x == x and abs(x) != float("inf") else None


@handle_errors
def bench_retina_command(
    tessellation: str = typer.Option("50k", help="Shipped name (50k, 8k) or tessellation file."),
    width: int = typer.Option(1280, help="Image width."),
    height: int = typer.Option(800, help="Image height."),
    scale: float = typer.Option(0.7, help="Cortical scale (0.7 = the paper's training size)."),
    repeats: int = typer.Option(5, min=1, help="Timed runs per figure (median reported)."),
    lens_width: float = typer.Option(None, help="Lens width in px (926: the paper's lens)."),
    retinavision: Path = typer.Option(
        None, help="Time the retinas `retina import` makes of this RetinaVision node table "
        "(.pkl), sub-pixel and rounded centres side by side, instead of --tessellation."),
    json_out: Path = bench_json_option(),
) -> None:
    """Retina speed: build time, sample and image->cortical ms/frame, speed-up over the loop.

    Example: `retinakit bench retina --tessellation 8k --width 320 --height 200`
    \f
    For the 50k retina on RGB 1280x800: batch 1 and 8, one CPU thread and all threads (and
    CUDA when present), the torch path and the native one side by side, and the per-node
    reference loop, all timed in the same run and the same way (warm-up, median).
    """
    from retinakit.benchmarks.record import machine_state
    from retinakit.benchmarks.retina import bench_retina

    as_json = str(json_out) == "-"
    rv_table = str(retinavision) if retinavision else None
    require(rv_table is None or lens_width is None,
            "--lens-width scales a tessellation; a --retinavision table is used as is")
    options = {"tessellation": None if rv_table else tessellation, "width": width,
               "height": height, "scale": scale, "repeats": repeats, "lens_width": lens_width,
               "retinavision": rv_table}
    machine = machine_state()
    res = bench_retina(tessellation, width, height, scale=scale, repeats=repeats,
                       lens_width=lens_width, retinavision=rv_table,
                       log=None if as_json else (lambda m: out_console.print(m, style="dim")))
    figures = {**asdict(res), "speedup": res.speedup(),
               "native_speedup": {str(b): _finite(res.native_speedup(b)) for b in (1, 8)},
               "native_speedup_cpu": {str(b): _finite(res.native_speedup(b, "to_cortical_cpu_ms"))
                                      for b in (1, 8)}}
    save_bench(json_out, "retina", figures, options, machine)
    if as_json:
        return
    hc, wc = res.cortical_shape
    table = Table(title=(
        f"retina {res.nodes:,} nodes, RGB {res.image_width}x{res.image_height} -> cortex "
        f"{wc}x{hc} (scale {res.cortical_scale:g}); build {res.build_s:.2f} s; "
        f"{res.nnz:,} weights; {res.cpu_count} CPUs; native kernels: {res.native or 'not built'}"
    ), title_justify="left")
    # ms per frame: sample, image -> cortical (wall), image -> cortical (CPU time, 1 thread)
    placements = res.retinavision is not None
    for col in ("device", "threads", "batch", "path", *(("centres",) if placements else ()),
                "sample", "cortical", "cortical CPU", "frames/s"):
        table.add_column(col)
    for r in res.rows:
        cpu = r.get("to_cortical_cpu_ms")
        table.add_row(r["device"], str(r["threads"] or "-"), str(r["batch"]), r["path"],
                      *((str(r.get("centres")),) if placements else ()),
                      f"{r['sample_ms']:.2f}", f"{r['to_cortical_ms']:.2f}",
                      "-" if cpu is None else f"{cpu:.2f}", f"{1e3 / r['to_cortical_ms']:,.0f}")
    out_console.print(table)
    out_console.print("ms per frame: sample, image->cortical (wall), image->cortical (CPU time "
                      "of the calling thread, 1-thread rows); frames/s of image->cortical")
    for b in (1, 8):
        ratio, cpu_ratio = res.native_speedup(b), res.native_speedup(b, "to_cortical_cpu_ms")
        if ratio == ratio:
            out_console.print(f"image->cortical, 1 thread, batch {b}: native {ratio:.1f}x the "
                              f"torch path (wall), {cpu_ratio:.1f}x (CPU time)")
    out_console.print(
        f"reference per-node loop: {res.reference_ms:,.0f} ms/frame (timed on "
        f"{res.reference_nodes_timed} nodes, scaled; warmed up, median of {res.repeats}); "
        f"speed-up of sampling (1 thread, batch 8): {res.speedup():,.0f}x"
    )


register_stage(retina_app, "show", show)
register_stage(retina_app, "tessellate", tessellate)


def register(app: typer.Typer) -> None:
    app.add_typer(retina_app, name="retina")
    register_stage(bench_app, "retina", bench_retina_command,
                   common=("tessellation", "width", "height", "scale"))
