"""``retinakit scene``: a picture of the scenes a set of options makes (objects, tables,
randomisation), before collecting or evaluating with them."""

from __future__ import annotations

from pathlib import Path

import typer

from retinakit_cli.app import handle_errors, out_console
from retinakit_cli.scene_options import (
    colour_option,
    object_option,
    object_scale_option,
    parse_colour_option,
    parse_factors,
    table_option,
)


@handle_errors
def scene_command(
    object_: str = object_option(None),
    object_scale: float = object_scale_option(),
    colour: str = colour_option(),
    table: str = table_option(),
    randomise: str = typer.Option(None, "--randomise",
                                  help="Factors drawn per episode (objects, colours, table, "
                                       "light, camera; see collect --help)."),
    second_object: str = typer.Option(None, "--second-object", help="A second object in view."),
    n: int = typer.Option(12, "--n", min=1, max=200, help="Episodes to show."),
    seed: int = typer.Option(0, "--seed", help="Episode i uses seed + i (as evaluate does)."),
    width: int = typer.Option(320, "--width", help="Camera width, pixels."),
    height: int = typer.Option(200, "--height", help="Camera height, pixels."),
    retina: Path = typer.Option(None, "--retina",
                                help="Also draw each view's cortical image through this retina."),
    scale: float = typer.Option(0.35, "--scale", help="With --retina: cortical image scale."),
    out: Path = typer.Option(Path("scenes.png"), "--out", "-o", help="PNG to write."),
) -> None:
    """Draw the first view of N episodes (the target's (u, v) marked) as one PNG, and with
    --retina the cortical image each becomes: see what `collect` or `evaluate` with the same
    options will show, e.g. `retinakit scene --randomise objects,colours,table,light,camera`.
    """
    from retinakit.errors import ConfigError
    from retinakit.sim import HandEyeConfig
    from retinakit.sim.objects import check_objects
    from retinakit.sim.preview import preview_scenes, write_png

    config = HandEyeConfig(width=width, height=height, object=object_ or "cube",
                           object_scale=object_scale, colour=parse_colour_option(colour),
                           table=table, randomise=parse_factors(randomise),
                           second_object=second_object)
    check_objects(config.object_spec, object_scale, view=config)
    model_retina = None
    if retina is not None:
        from retinakit.data.convert import check_retina_fits
        from retinakit.retina.retina import Retina

        if scale <= 0:
            raise ConfigError(f"--scale must be > 0, found {scale}")
        loaded = Retina.load(retina)
        check_retina_fits(loaded, width, height, retina, f"--width/--height ({width}x{height})")
        model_retina = loaded.with_cortical_scale(scale)
    image = preview_scenes(config, range(seed, seed + n), model_retina)
    write_png(image, out)
    out_console.print(f"wrote {out} ({n} scenes)")


def register(app: typer.Typer) -> None:
    app.command("scene")(scene_command)
