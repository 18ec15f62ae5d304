"""Options that describe the scene (shared by ``collect``, ``evaluate`` and ``track``) and how a
vision locator looks at it (``evaluate``, ``track``): one wording each."""

from __future__ import annotations

from typing import Any

import typer

from retinakit_cli.panels import LOCATOR_PANEL, SCENE_PANEL
from retinakit_cli.stage_options import field_option

OBJECT_HELP = (
    "The target: cube (the paper's blue cube), duck, teddy; a URDF or OBJ/STL file (a path, or "
    "relative to pybullet_data, e.g. sphere_small.urdf); a set drawn from per episode: "
    "primitives (boxes, cylinders, spheres, capsules of 2-12 cm), random-train / random-test "
    "(pybullet_data's random_urdfs split 80/20 by index), random (all), mesh-objects (duck, "
    "teddy), train (primitives + random-train), awkward-train / awkward-test (L-, T-shapes, "
    "arms / mugs, U-shapes, pybullet_data's mug); or a comma list of these."
)
TABLE_HELP = (
    "The table top: default (pybullet_data's wood), train, procedural, textured, cluttered or "
    "test (sets drawn per episode: the shipped training textures with the wood and flat "
    "colours; a texture generated for each episode with the wood and flat colours; a generated "
    "texture every episode, from two more families too; half of those, half object-sized "
    "shapes strewn over the table; or the test textures never trained on), a "
    "texture name (wood-1; see datasets/textures), an image file, or R,G,B."
)


#: The environment's config: the defaults of a scene option whose command names no other.
_ENV = "retinakit.sim.config:HandEyeConfig"
_AGENT_EVAL = "retinakit.agent.evaluate:EvaluateAgentConfig"


def object_option(default: str | None = "cube", panel: str = SCENE_PANEL) -> Any:
    # None: unset leaves the stage config's own default (which the help names)
    return typer.Option(default, "--object", help=OBJECT_HELP, show_default=default is not None,
                        rich_help_panel=panel)


def object_scale_option(ref: str = _ENV, panel: str = SCENE_PANEL) -> Any:
    return field_option(ref, "object_scale", "--object-scale", rich_help_panel=panel,
                        help="Uniform scale of a URDF or mesh file given to --object.")


def task_option(ref: str, panel: str = SCENE_PANEL) -> Any:
    """``--task``: a task variant of the scene (``retinakit.sim.tasks``)."""
    return field_option(
        ref, "task", "--task", rich_help_panel=panel,
        help="A task variant (its preset of scene options, retinakit.sim.tasks): paper, small "
             "(1.2-3 cm cubes), lookalike (3 look-alike cubes, the target told apart by a fine "
             "checker mark), clutter (cluttered textured tables).")


def label_centre_option(ref: str = _ENV, panel: str = SCENE_PANEL) -> Any:
    """``--label-centre``: which point of an object its label, reward and "centred" follow."""
    return field_option(
        ref, "label_centre", "--label-centre", rich_help_panel=panel,
        help="The object's centre (labels, reward, centred): core (the middle of its body seen "
             "from above, thin handles and arms left out), box (its bounding box's centre: the "
             "label before issue #58), silhouette, hull or inscribed; see "
             "docs/concepts/object-centre.md. Alike for the cube and primitives.")


def colour_option(panel: str = SCENE_PANEL) -> Any:
    return typer.Option(None, "--colour", rich_help_panel=panel,
                        help="The target's colour R,G,B (0-1 or 0-255); default: its own (the "
                             "cube and primitives are blue).")


def table_option(ref: str = _ENV, panel: str = SCENE_PANEL) -> Any:
    return field_option(ref, "table", "--table", help=TABLE_HELP, rich_help_panel=panel)


def parse_colour_option(text: str | None) -> tuple[float, float, float] | None:
    """--colour R,G,B -> RGB in 0-1 (one-line error for anything else)."""
    if text is None:
        return None
    from retinakit.sim.appearance import parse_colour

    return parse_colour(text)


def parse_factors(text: str | None) -> tuple[str, ...]:
    """--randomise a,b,c -> ("a", "b", "c") (validated by the environment's config)."""
    return tuple(f.strip() for f in (text or "").split(",") if f.strip())


def fixations_option(ref: str = _AGENT_EVAL, panel: str = LOCATOR_PANEL) -> Any:
    """``--fixations``: looks per frame of a vision locator (retinakit.vision.fixations)."""
    return field_option(
        ref, "fixations", "--fixations", rich_help_panel=panel,
        help="--locator vision: look at every frame from this many fixations "
        "(1, or a k x k grid: 9, 25) and average the (u, v) each gives, moved back by its shift "
        "(small eye movements: the object falls on other retinal cells each time).")


def stereo_option(ref: str = _AGENT_EVAL, panel: str = LOCATOR_PANEL) -> Any:
    """``--stereo``: a second camera beside the first (retinakit.vision.stereo)."""
    return field_option(
        ref, "stereo", "--stereo", rich_help_panel=panel,
        help="--locator vision: render a second view beside the camera, the "
        "table this fraction of the image width apart in the two (0.075: 24 px at 320 wide, an "
        "8.6 cm baseline), and show the network the frame with the table flattened around what "
        "stands up from it (what does not move with the table). 0: one camera.")


def saccade_option(ref: str = _AGENT_EVAL, panel: str = LOCATOR_PANEL) -> Any:
    """``--saccade``: spacing of the ``--fixations`` grid."""
    return field_option(ref, "saccade", "--saccade", rich_help_panel=panel,
                        help="Spacing of the --fixations grid, a fraction "
                        "of the image height (0.05: 10 px at 320x200, chosen for the any-object "
                        "locator; at 1280x800 the 50k retina's resnet64_retina50k does best "
                        "with 0.0125, 10 px: RESULTS.md, the paper's camera).")
