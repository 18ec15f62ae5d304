"""``retinakit evaluate``: one command for every trained artifact, dispatched on its kind.

``EVALUATORS`` maps an artifact kind to the function that evaluates it. The agent's branch is a
new entry (a function with the same signature) plus its options on the command.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import typer
from rich.table import Table

from cli.app import handle_errors, out_console
from retinakit.artifacts import read_info
from retinakit.errors import ConfigError


def _evaluate_vision_model(model: Path, options: dict[str, Any]) -> None:
    from retinakit.vision.evaluate import EvaluateVisionConfig, evaluate_vision

    if options.get("data") is None:
        raise ConfigError("--data: a cortical artifact is required to evaluate a vision model")
    cfg = EvaluateVisionConfig(
        model=str(model), data=str(options["data"]),
        out=None if options.get("out") is None else str(options["out"]),
        figures=None if options.get("figures") is None else str(options["figures"]),
        batch_size=options["batch_size"], limit=options["limit"], device=options["device"],
    )
    result = evaluate_vision(cfg)
    m = result.metrics
    table = Table(title=f"{model} on {cfg.data} ({m['subset']}, {m['n']} images)", show_header=False,
                  title_justify="left")
    table.add_column(style="bold")
    table.add_column(justify="right")
    for key in ("mse", "mae_u", "mae_v", "mae", "mean_error_uv", "mae_px_u", "mae_px_v",
                "mean_error_px", "median_error_px"):
        table.add_row(key, f"{m[key]:.2f}" if "px" in key else f"{m[key]:.5f}")
    out_console.print(table)
    ecc = Table(title="error by eccentricity |(u, v)| of the target", title_justify="left")
    for col in ("bin", "count", "mean error (u, v)", "mean error (px)"):
        ecc.add_column(col, justify="right")
    t = result.eccentricity
    for i, count in enumerate(t["count"]):
        uv, px = t["mean_error_uv"][i], t["mean_error_px"][i]
        ecc.add_row(f"{t['edges'][i]:.2f}-{t['edges'][i + 1]:.2f}", str(count),
                    "-" if math.isnan(uv) else f"{uv:.4f}", "-" if math.isnan(px) else f"{px:.2f}")
    out_console.print(ecc)
    if result.out:
        out_console.print(f"wrote {result.out}")
    for fig in result.figures:
        out_console.print(f"wrote {fig}")


#: Artifact kind -> evaluator(artifact path, options of the command).
EVALUATORS: dict[str, Callable[[Path, dict[str, Any]], None]] = {
    "vision_model": _evaluate_vision_model,
}


@handle_errors
def evaluate(
    artifact: Path = typer.Argument(..., help="A trained artifact: vision_model (agents: next)."),
    data: Path = typer.Option(None, "--data", help="vision_model: the cortical artifact to test on."),
    out: Path = typer.Option(None, "--out", "-o", help="Write an evaluation artifact here."),
    figures: Path = typer.Option(None, "--figures", help="Write PNG figures into this folder."),
    batch_size: int = typer.Option(128, help="Images per forward pass."),
    limit: int = typer.Option(0, help="Evaluate the first N test items only (0: all)."),
    device: str = typer.Option("auto", help="auto (CUDA when available), cpu or cuda."),
) -> None:
    """Evaluate a trained artifact; what is measured depends on its kind.

    vision_model: test-split MSE, mean absolute (u, v) error, error in camera pixels, error by
    eccentricity, loss-curve and error-scatter figures (the split recorded in the model is used
    when --data is its training dataset; the whole file otherwise).
    """
    kind = read_info(artifact).kind
    if kind not in EVALUATORS:
        raise ConfigError(
            f"{artifact}: cannot evaluate a '{kind}' artifact (expected one of: {', '.join(sorted(EVALUATORS))})"
        )
    EVALUATORS[kind](artifact, {"data": data, "out": out, "figures": figures,
                                "batch_size": batch_size, "limit": limit, "device": device})


def register(app: typer.Typer) -> None:
    app.command("evaluate")(evaluate)
