"""``retinakit train-vision`` (and ``retinakit bench vision``): ResNets on cortical images."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING

import typer
from rich.table import Table

from retinakit.benchmarks.vision import DEFAULT_CORTICAL_SHAPE
from retinakit.config import require
from retinakit_cli.app import bench_app, bench_json_option, handle_errors, out_console, save_bench
from retinakit_cli.backend_options import (
    backend_option,
    make_backend,
    ray_address_option,
    task_cpus_option,
    task_gpus_option,
)
from retinakit_cli.log_options import (
    log_dir_of,
    no_tensorboard_option,
    tensorboard_option,
    wandb_option,
)
from retinakit_cli.output_options import force_option, on_existing, restart_option, resume_option
from retinakit_cli.stage_options import (
    OUTPUT_PANEL,
    RUNTIME_PANEL,
    TRAINING_PANEL,
    config_option,
    field_option,
    like_layer,
    like_option,
    print_config_option,
    print_stage,
    register_stage,
    resolve_config,
)

if TYPE_CHECKING:
    from retinakit.vision.train import TrainVisionConfig

_C = "retinakit.vision.train:TrainVisionConfig"


def _parse_list(text: str | None, option: str, cast: type) -> tuple:
    if not text:
        return ()
    try:
        values = tuple(cast(v.strip()) for v in text.split(",") if v.strip())
    except ValueError:
        values = ()
    require(bool(values), f"{option}: expected a comma list such as 0,1,2, found {text!r}")
    return values


def _run_log_dir(run: TrainVisionConfig, n_runs: int, tensorboard: Path | None,
                 no_tensorboard: bool) -> Path | None:
    """A run's log folder: a sweep's runs share --tensorboard DIR in folders of their own."""
    if tensorboard is not None and n_runs > 1:
        tensorboard = tensorboard / Path(run.out).stem
    return log_dir_of(Path(run.out), tensorboard, no_tensorboard)


@handle_errors
def train_vision_command(
    ctx: typer.Context,
    data: Path = typer.Argument(None, help="The cortical artifact (from `retinakit convert`).",
                                show_default=False),
    arch: str = field_option(
        _C, "arch", "--arch", help="resnet64 (Table I), resnet128 (Table II), or one with "
        "_coord, _spatial, _spatial_offset[_context] (below)."),
    out: Path = field_option(_C, "out", "--out", "-o", path=True,
                             help="The vision_model artifact to write."),
    epochs: int = field_option(_C, "epochs", "--epochs", help="Passes over the training split."),
    init_from: Path = typer.Option(
        None, "--init-from", help="Fine-tune: start from this vision_model's best weights.",
        show_default=False),
    like: Path = like_option("architecture"),
    config: Path = config_option(),
    print_config: bool = print_config_option(),
    limit: int = field_option(_C, "limit", "--limit", rich_help_panel=TRAINING_PANEL,
                              help="Use only the first N images (0: all), for quick runs."),
    batch_size: int = field_option(_C, "batch_size", "--batch-size",
                                   rich_help_panel=TRAINING_PANEL),
    lr: float = field_option(_C, "lr", "--lr", rich_help_panel=TRAINING_PANEL,
                             help="Initial SGD learning rate (÷10 on a plateau)."),
    lr_patience: int = field_option(
        _C, "lr_patience", "--lr-patience", rich_help_panel=TRAINING_PANEL,
        help="Epochs without a better validation loss before the learning rate drops ÷10 "
        "(the paper: 10; fewer suits short runs)."),
    min_lr: float = field_option(
        _C, "min_lr", "--min-lr", rich_help_panel=TRAINING_PANEL,
        help="Stop when converged: at the plateau that would take the learning rate below "
        "this (0: run every epoch). From --lr 0.01, 1e-4 trains at 0.01, 0.001 and 0.0001; "
        "--epochs stays the upper bound."),
    val_fraction: float = field_option(_C, "val_fraction", "--val-fraction",
                                       rich_help_panel=TRAINING_PANEL,
                                       help="Fraction held out for validation/testing."),
    split_by: str = field_option(_C, "split_by", "--split-by", rich_help_panel=TRAINING_PANEL,
                                 help="Hold out whole 'episode's or single 'row's."),
    seed: int = field_option(_C, "seed", "--seed", rich_help_panel=TRAINING_PANEL,
                             help="Seed of the split, initial weights and batch order."),
    precise_bn: int = field_option(
        _C, "precise_bn", "--precise-bn", rich_help_panel=TRAINING_PANEL,
        help="Before each validation, re-estimate batch norm's statistics from this many "
        "training batches with the epoch's weights (PreciseBN; 0: off, the paper's recipe). "
        "At lr 0.01 the running averages lag the weights and can make the validation loss, "
        "which picks the best epoch and drops the learning rate, many times too high; "
        "100 batches cost a few % of an epoch."),
    seeds: str = typer.Option(
        None, "--seeds", rich_help_panel=TRAINING_PANEL, show_default=False,
        help="A sweep: one run per seed (comma list), e.g. 0,1,2; each run writes "
        "OUT_<arch>_seed<S>.h5."),
    archs: str = typer.Option(
        None, "--archs", rich_help_panel=TRAINING_PANEL, show_default=False,
        help="A sweep: one run per architecture (comma list) and seed."),
    resume: bool = resume_option(
        "Continue an interrupted run (OUT.partial) from its last checkpoint, with the weights "
        "an uninterrupted run would have; --epochs and --min-lr may differ from its start (to "
        "train on, or to stop once converged). A finished OUT that stopped at its --epochs "
        "trains on to a larger --epochs (replaced at the end)."),
    restart: bool = restart_option(),
    force: bool = force_option(),
    checkpoint_minutes: float = field_option(
        _C, "checkpoint_minutes", "--checkpoint-minutes", rich_help_panel=OUTPUT_PANEL,
        help="Also checkpoint within an epoch this often (0: at epoch ends only), so a "
        "kill loses at most this much; Ctrl-C saves at the next batch, then stops."),
    device: str = field_option(_C, "device", "--device", rich_help_panel=RUNTIME_PANEL,
                               help="auto (CUDA when available), cpu or cuda."),
    num_threads: int = field_option(
        _C, "num_threads", "--num-threads", rich_help_panel=RUNTIME_PANEL,
        help="CPU threads (0: every core, or OMP_NUM_THREADS where set; 1 beside another job)."),
    precision: str = field_option(
        _C, "precision", "--precision", rich_help_panel=RUNTIME_PANEL,
        help="fp32, or bf16 mixed precision (~2x faster on CPUs with AMX/AVX512-BF16 "
        "and recent GPUs; several times slower on CPUs without them)."),
    cache_max_mb: float = field_option(
        _C, "cache_max_mb", "--cache-max-mb", rich_help_panel=RUNTIME_PANEL,
        help="Keep the images in memory when they take at most this many MiB; else stream."),
    backend: str = backend_option(),
    ray_address: str = ray_address_option(),
    task_cpus: float = task_cpus_option(),
    task_gpus: float = task_gpus_option(),
    tensorboard: Path = tensorboard_option(),
    no_tensorboard: bool = no_tensorboard_option(),
    wandb: str = wandb_option(),
) -> None:
    """Train a ResNet to predict the object's (u, v) from cortical images (the paper's recipe).

    Example: `retinakit train-vision cortical.h5 --epochs 60 --min-lr 1e-4 --out vision.h5`
    \f
    MSE loss, SGD lr 0.01 momentum 0.9 weight decay 1e-5, batch 32, lr ÷10 when the validation
    loss has not improved for 10 epochs, 20% held out. Checkpoints into OUT.partial after every
    epoch and every --checkpoint-minutes within one (Ctrl-C: at the next batch); --resume
    continues from there. The artifact keeps the best (lowest validation loss) weights.

    Architectures (--arch): resnet64 (Table I) or resnet128 (Table II); resnet64_coord /
    resnet128_coord: the same with coordinate input channels (CoordConv), for locators of
    objects of any size and shape; ..._spatial (e.g. resnet64_coord_spatial): a soft-argmax head
    that reads (u, v) off the retina's geometry, for unseen backgrounds; ..._spatial_offset: each
    cell also votes for the object's centre; ..._spatial_offset_context: each cell's score also
    sees the whole image's features, to tell the object from look-alike table patterns.

    Train until converged: `--epochs 60 --min-lr 1e-4` ends at the plateau after the learning
    rate reached 1e-4 (two drops), or after 60 epochs; `retinakit inspect` says which. Not
    converged after 60? The same command with `--epochs 90 --resume` goes on from epoch 60.

    Fine-tune (--init-from MODEL): start from that model's best weights (the same cortical
    images; a model with another head keeps what the two share). Its held-out rows stay held out
    when the data is its file or a merge of it with new data. More data later? `retinakit merge
    old.h5 new.h5 --out all.h5`, then `train-vision all.h5 --init-from model.h5 --lr 0.001
    --epochs 20` goes on from the trained model and never tests on images it learnt from.

    A sweep (--seeds and/or --archs) trains every (architecture, seed) run, one after another
    here or all at once with --backend ray (a Ray worker each, --task-gpus 1 for a GPU each).

    TensorBoard event files (losses, validation pixel error, learning rate, images/s, and
    cortical images with their true and predicted (u, v)) go to OUT_tb/ unless told; a sweep
    with --tensorboard DIR logs each run into DIR/<its OUT stem>.
    """
    from retinakit.vision.train import (
        TrainVisionConfig,
        sweep_configs,
        train_vision,
        train_vision_sweep,
    )

    flags = dict(data="" if data is None else str(data), out=str(out), arch=arch,
                 epochs=epochs, limit=limit, batch_size=batch_size, lr=lr,
                 lr_patience=lr_patience, min_lr=min_lr, val_fraction=val_fraction,
                 split_by=split_by, seed=seed, cache_max_mb=cache_max_mb, device=device,
                 num_threads=num_threads, checkpoint_minutes=checkpoint_minutes,
                 precision=precision, precise_bn=precise_bn,
                 init_from=str(init_from) if init_from else "")
    cfg, _ = resolve_config(ctx, TrainVisionConfig, "train-vision", flags, config_file=config,
                            like=like_layer(like))
    if print_config:
        print_stage("train-vision", cfg)
        return
    require(bool(cfg.data), "train-vision: missing DATA, the cortical artifact (give it on the "
                            "command line, or as data: in --config)")
    runner = make_backend(backend, ray_address, cpus=task_cpus, gpus=task_gpus)
    runs = sweep_configs(cfg, _parse_list(archs, "--archs", str),
                         _parse_list(seeds, "--seeds", int))
    runs = [replace(run, log_dir=str(_run_log_dir(run, len(runs), tensorboard, no_tensorboard)
                                     or ""), wandb=wandb or "") for run in runs]
    mode = on_existing(resume, restart, force)
    if len(runs) == 1 and not runner.is_ray:
        results = [train_vision(runs[0], on_existing=mode, backend=runner)]
    else:
        results = train_vision_sweep(runs, on_existing=mode, backend=runner)
    for result in results:
        ended = " (converged: below --min-lr)" if result.converged else ""
        out_console.print(
            f"wrote {result.path}: {result.epochs_done} epochs{ended}, best validation MSE "
            f"{result.best_val_loss:.5f} at epoch {result.best_epoch}"
        )


@handle_errors
def bench_vision_command(
    height: int = typer.Option(
        DEFAULT_CORTICAL_SHAPE[0], help="Cortical image height (50k retina x 0.7)."
    ),
    width: int = typer.Option(
        DEFAULT_CORTICAL_SHAPE[1], help="Cortical image width (50k retina x 0.7)."
    ),
    batch_size: int = typer.Option(32, help="Images per step."),
    steps: int = typer.Option(3, min=1, help="Timed steps per figure."),
    warmup: int = typer.Option(1, min=0, help="Untimed steps first."),
    arch: list[str] = typer.Option(
        ["resnet64", "resnet128"], "--arch", help="Architectures (repeatable)."
    ),
    device: list[str] = typer.Option(
        None, "--device", help="cpu and/or cuda (default: cpu, and cuda when present)."
    ),
    num_threads: int = typer.Option(
        0, help="CPU threads (0: every core, or OMP_NUM_THREADS where set; 1 beside another job)."
    ),
    precision: list[str] = typer.Option(
        ["fp32", "bf16"], "--precision", help="fp32 and/or bf16 (repeatable)."
    ),
    json_out: Path = bench_json_option(),
) -> None:
    """Training and inference images/s of ResNet64 and ResNet128 at a cortical size.

    Example: `retinakit bench vision --arch resnet64 --precision fp32 --num-threads 1`
    """
    from retinakit.benchmarks.record import machine_state
    from retinakit.benchmarks.vision import bench_vision

    require(height >= 8 and width >= 8, f"height and width must be >= 8, found {height}x{width}")
    options = {"height": height, "width": width, "batch_size": batch_size, "steps": steps,
               "warmup": warmup, "arch": list(arch), "device": list(device or []),
               "num_threads": num_threads, "precision": list(precision)}
    machine = machine_state()
    results = bench_vision(
        tuple(arch),
        (height, width),
        batch_size,
        steps,
        warmup,
        tuple(device) if device else None,
        num_threads,
        tuple(precision),
    )
    save_bench(json_out, "vision", {"rows": results}, options, machine)
    if str(json_out) == "-":
        return
    table = Table(title=f"vision: {height}x{width} cortical images, batch {batch_size}")
    for col in ("architecture", "params", "device", "precision", "train img/s", "inference img/s"):
        table.add_column(col, justify="right")
    for r in results:
        table.add_row(
            r.architecture,
            f"{r.n_parameters:,}",
            r.device,
            r.precision,
            f"{r.train_images_per_s:.1f}",
            f"{r.infer_images_per_s:.1f}",
        )
    out_console.print(table)


def register(app: typer.Typer) -> None:
    register_stage(app, "train-vision", train_vision_command)
    register_stage(bench_app, "vision", bench_vision_command,
                   common=("arch", "device", "precision", "num_threads"))
