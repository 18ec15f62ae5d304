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
from retinakit_cli.stage_options import (
    SCENE_PANEL,
    config_option,
    field_option,
    given,
    like_layer,
    like_option,
    print_config_option,
    print_stage,
    register_stage,
    resolve_config,
    retina_layer,
)

_C = "retinakit.sim.config:HandEyeConfig"
_CONVERT = "retinakit.data.convert:ConvertConfig"


@handle_errors
def scene_command(
    ctx: typer.Context,
    n: int = typer.Option(12, "--n", min=1, max=200, help="Episodes to show."),
    width: int = field_option(_C, "width", "--width", help="Camera width, pixels."),
    height: int = field_option(_C, "height", "--height", help="Camera height, pixels."),
    retina: Path = typer.Option(None, "--retina", show_default=False,
                                help="Also draw them through this retina (or vision model), "
                                     "at its image size unless given."),
    scale: float = field_option(_CONVERT, "scale", "--scale",
                                help="With --retina: cortical image scale."),
    out: Path = typer.Option(Path("scenes.png"), "--out", "-o", help="PNG to write."),
    like: Path = like_option("camera size, scene, retina and cortical scale"),
    config: Path = config_option(),
    print_config: bool = print_config_option(),
    object_: str = object_option(None),
    object_scale: float = object_scale_option(_C),
    colour: str = colour_option(),
    table: str = table_option(_C),
    randomise: str = typer.Option(None, "--randomise", rich_help_panel=SCENE_PANEL,
                                  help="Factors drawn per episode (objects, colours, table, "
                                       "light, camera; see collect --help)."),
    second_object: str = field_option(_C, "second_object", "--second-object",
                                      rich_help_panel=SCENE_PANEL,
                                      help="A second object in view."),
    seed: int = typer.Option(0, "--seed", rich_help_panel=SCENE_PANEL,
                             help="Episode i uses seed + i (as evaluate does)."),
) -> None:
    """A PNG of N episodes' first views (with --retina, their cortical images too).

    Example: `retinakit scene --like model_cards/resnet64_retina/resnet64_retina.h5`
    \f
    The target's (u, v) is marked: what `collect` or `evaluate` with the same options will show.
    --like ARTIFACT (a zoo model or any artifact) draws the scenes at its camera size, with its
    scene settings, through its retina at its cortical scale; flags override it. Domain
    randomisation: `retinakit scene --randomise objects,colours,table,light,camera`.
    """
    from retinakit.errors import ConfigError
    from retinakit.like import SCENE_FIELDS
    from retinakit.sim import HandEyeConfig
    from retinakit.sim.objects import check_objects
    from retinakit.sim.preview import preview_scenes, write_png

    # the camera size of --retina (then of --like) unless given
    taken = {**retina_layer(retina),
             **like_layer(like, "width", "height", "retina", "scale", *SCENE_FIELDS)}
    flags = dict(width=width, height=height, object=object_, object_scale=object_scale,
                 colour=parse_colour_option(colour), table=table,
                 randomise=parse_factors(randomise), second_object=second_object)
    config_, _ = resolve_config(ctx, HandEyeConfig, "scene", flags, config_file=config,
                                like=taken, params={"object": "object_"})
    if retina is None and "retina" in taken:
        retina = Path(taken["retina"])
    if not given(ctx, "scale") and "scale" in taken:
        scale = taken["scale"]
    if print_config:
        print_stage("scene", config_, out)
        return
    check_objects(config_.object_spec, config_.object_scale, view=config_)
    model_retina = None
    if retina is not None:
        from retinakit.data.convert import check_retina_fits
        from retinakit.retina.retina import Retina

        if scale <= 0:
            raise ConfigError(f"--scale must be > 0, found {scale}")
        loaded = Retina.load(retina)
        check_retina_fits(loaded, config_.width, config_.height, retina,
                          f"--width/--height ({config_.width}x{config_.height})")
        model_retina = loaded.with_cortical_scale(scale)
    image = preview_scenes(config_, range(seed, seed + n), model_retina)
    write_png(image, out)
    out_console.print(f"wrote {out} ({n} scenes)")


def register(app: typer.Typer) -> None:
    register_stage(app, "scene", scene_command)
