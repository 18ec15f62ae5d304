"""``retinakit merge``: one dataset from several of the same kind and geometry."""

from __future__ import annotations

from pathlib import Path

import typer

from retinakit.config import require
from retinakit_cli.app import handle_errors, out_console
from retinakit_cli.output_options import force_option, on_existing
from retinakit_cli.stage_options import (
    config_option,
    file_stage,
    given,
    print_config_option,
    register_stage,
)


@handle_errors
def merge_command(
    ctx: typer.Context,
    inputs: list[Path] = typer.Argument(None, help="Two or more images artifacts (one image "
                                                   "size), or cortical artifacts (one retina "
                                                   "and size).", show_default=False),
    out: Path = typer.Option(None, "--out", "-o", help="The merged artifact to write.",
                             show_default=False),
    config: Path = config_option(),
    print_config: bool = print_config_option(),
    force: bool = force_option(),
) -> None:
    """Merge datasets: rows in input order, episodes renumbered so they stay distinct.

    Example: `retinakit merge cortical.h5 guided.h5 --out mixed.h5`
    \f
    /labels/source records the input of every row. For example, random exploration plus
    episodes guided by an agent (data near the image centre, where an agent looks after its
    first move): collect --policy agent.h5 --policy-fraction 1 --retina retina.h5 --out
    guided.h5, then merge cortical.h5 guided.h5 --out mixed.h5. --config takes an experiment's
    merge stage ({run: merge, inputs: {inputs: [A.h5, B.h5]}, out: C.h5}).
    """
    from omegaconf import OmegaConf

    from retinakit.data.merge import merge

    if config is not None:
        block = file_stage(config, "merge")
        listed = (block.get("inputs") or {}).get("inputs") or []
        if not inputs:
            inputs = [Path(str(p)) for p in listed]
        if not given(ctx, "out") and block.get("out") is not None:
            out = Path(str(block["out"]))
    require(bool(inputs), "merge: missing INPUTS (give them on the command line, or as "
                          "inputs: {inputs: [...]} in --config)")
    require(out is not None, "merge: missing --out (or out: in --config)")
    if print_config:
        typer.echo(OmegaConf.to_yaml(OmegaConf.create(
            {"run": "merge", "inputs": {"inputs": [str(p) for p in inputs]}, "out": str(out),
             "config": {}})).rstrip("\n"))
        return
    path = merge([str(p) for p in inputs], out, on_existing=on_existing(force=force))
    out_console.print(f"wrote {path} (merged {len(inputs)} datasets)")


def register(app: typer.Typer) -> None:
    register_stage(app, "merge", merge_command)
