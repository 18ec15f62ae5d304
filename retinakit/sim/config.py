"""Configuration of the hand-eye environment (one dataclass, every field documented).

The geometry defaults are chosen together (see ``scene.py``): the camera sits on the Panda's
grasp frame ``camera_height`` m above the table and looks straight down with a vertical field of
view ``fov_deg``; at the cube's top face the view's half-extent is ~0.31 m along world x (image
height) and ~0.50 m along world y (image width), a bit more than the largest move
``action_scale`` = (0.26, 0.40) m plus the object's size. Because every target is clamped to
within ``action_scale`` of the object, the object never leaves the view, and one move can
centre any visible object.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from retinakit.config import require
from retinakit.errors import ConfigError
from retinakit.sim.appearance import FACTORS, TABLE_SETS, parse_table
from retinakit.sim.centre import DEFAULT_LABEL_CENTRE, LABEL_CENTRES
from retinakit.sim.motion import MOTIONS as OBJECT_MOTIONS
from retinakit.sim.objects import BLUE, CUBE_HALF, parse_objects

OBSERVATIONS = ("dynamics", "image")
MOTIONS = ("teleport", "simulate")
RENDERERS = ("auto", "egl", "tiny")
LOCATORS = ("oracle", "threshold")
ARM_MESHES = ("collision", "visual")
#: Most look-alike distractors: the spawn region holds about four objects 0.12 m apart.
MAX_DISTRACTORS = 3


@dataclass
class HandEyeConfig:
    """Options of :class:`~retinakit.sim.env.HandEyeEnv`."""

    #: Camera image width in pixels (Baxter's hand camera: 1280). The long image axis follows
    #: world y, the axis of the 0.40 m move.
    width: int = 1280
    #: Camera image height in pixels (800); the short axis follows world x (the 0.26 m move).
    height: int = 800
    #: "dynamics": Box [u, v, x, y] with (u, v) from the locator; "image": Dict with "image"
    #: (uint8 H x W x 3) and "ee_xy" (float32 (2,)).
    observation: str = "dynamics"
    #: Name of the locator giving (u, v) in "dynamics" mode: "oracle" (projection, no render)
    #: or "threshold" (HSV threshold + moments on the rendered image). ``make_env(cfg, locator=)``
    #: may pass a locator object instead (e.g. a trained ResNet).
    locator: str = "oracle"
    #: "teleport": joints reset to the IK solution (fast, deterministic); "simulate": position
    #: control and physics steps until the arm settles.
    motion: str = "teleport"
    #: "egl" (PyBullet's EGL plugin; Mesa on a CPU), "tiny" (TinyRenderer) or "auto" (EGL with
    #: a TinyRenderer fallback). The renderer used is reported in ``info["renderer"]``.
    renderer: str = "auto"
    #: The target (see ``objects.py``): "cube" (the paper's), "duck", "teddy", a URDF or
    #: OBJ/STL file (a path, or relative to pybullet_data), a set drawn from per episode
    #: ("primitives", "random-train", "random-test", "random", "mesh-objects", "train"), or a
    #: comma list of these (one entry drawn per episode).
    object: str = "cube"
    #: Uniform scale of a URDF or mesh file named by ``object`` (members of sets are scaled
    #: to 2-15 cm by themselves).
    object_scale: float = 1.0
    #: Which point of an object is its centre (the label, the reward, "centred", the clamp;
    #: ``centre.py``): "core" (the middle of its body seen from above, thin handles and arms
    #: left out; always over the object), "box" (its bounding box's centre: the label before
    #: issue #58, and what artifacts that record no label_centre meant), "silhouette" (the
    #: centroid of its top-down silhouette), "hull" (its convex hull's) or "inscribed" (the
    #: centre of the largest circle inside the silhouette). The cube and primitives: all alike.
    label_centre: str = DEFAULT_LABEL_CENTRE
    #: The cube's side drawn per episode, log-uniform in (smallest, largest) metres; None: the
    #: paper's 5 cm cube. Only for ``object="cube"`` (the small-target task, ``tasks.py``).
    cube_sizes: tuple[float, float] | None = None
    #: Look-alike distractors: copies of the target (same object, same colour) placed beside it.
    #: With any, the target carries a fine checker mark on its top and each distractor a plain
    #: grey mark of the same mean colour (``scene.py``), so only fine detail tells them apart;
    #: the label, the reward and the clamp follow the target (the look-alike task).
    distractors: int = 0
    #: RGB colour (0-1) of the target; None keeps the object's own colours (the cube and the
    #: primitives are blue). Colour thresholding is only promised for the blue cube.
    colour: tuple[float, float, float] | None = None
    #: A second object shown beside the target (same specs as ``object``), or None. The oracle,
    #: the reward and the clamp follow the target only.
    second_object: str | None = None
    #: RGB colour of the second object (None: its own colours; the cube default is blue).
    second_colour: tuple[float, float, float] | None = (1.0, 0.0, 0.0)
    #: Domain randomisation: the factors drawn per episode, a subset of "objects", "colours",
    #: "table", "light", "camera" (see ``appearance.py``). Empty: the paper's scene.
    randomise: tuple[str, ...] = ()
    #: The table top: "default" (pybullet_data's wood), a set drawn per episode ("train",
    #: "procedural": a texture generated per episode, "textured": always a generated texture,
    #: "cluttered": half of those, half shapes strewn over the table, "test": shipped
    #: textures never trained on), a shipped texture name ("wood-1"), an image
    #: file, or a flat colour "R,G,B".
    table: str = "default"
    #: Steps per episode before truncation (the paper evaluates 5-step episodes).
    max_episode_steps: int = 5
    #: Largest move per step in metres along world (x, y): the paper's (0.26, 0.40). Also the
    #: clamp: the end effector stays within this distance of the target object.
    action_scale: tuple[float, float] = (0.26, 0.40)
    #: Height of the camera (grasp frame) above the table top, metres.
    camera_height: float = 0.45
    #: Vertical field of view of the camera, degrees (horizontal follows from width/height).
    fov_deg: float = 77.0
    #: Object spawn region on the table, world (x_min, x_max, y_min, y_max), metres.
    spawn_region: tuple[float, float, float, float] = (0.30, 0.50, -0.20, 0.20)
    #: Reachable end-effector region: distance from the arm's base axis, (min, max) metres.
    #: Targets outside are moved inside (not an error) before the object clamp.
    reach: tuple[float, float] = (0.25, 0.60)
    #: Random yaw of the object at spawn.
    random_yaw: bool = True
    #: |u| and |v| below this count as centred (info["centred"]).
    centred_tolerance: float = 0.05
    #: Most IK refinements per move (each: calculateInverseKinematics from the current joints).
    ik_iterations: int = 6
    #: Stop refining when the reached position is this close to the target, metres.
    ik_tolerance: float = 1e-3
    #: "simulate" only: most physics steps (240 Hz) to wait for the arm to settle.
    settle_steps: int = 480
    #: TinyRenderer: draw shadows. (PyBullet's EGL plugin always draws them.)
    shadows: bool = True
    #: Meshes drawn for the arm. The wrist camera sees the arm almost only through its shadow
    #: on the table, so "collision" (pybullet_data's low-poly collision meshes, ~3k triangles)
    #: gives nearly the same images (2% of pixels differ, along the shadow's edge) and renders
    #: ~35% faster on a CPU than "visual" (the detailed meshes, ~100k triangles).
    arm_mesh: str = "collision"
    #: How the target moves between control steps (``motion.py``): "static" (the paper's
    #: scene), "linear" (bouncing inside ``spawn_region``), "circle" or "random-walk". Its path
    #: is drawn from the episode's seed.
    object_motion: str = "static"
    #: Speed of a moving target, m/s: it moves ``object_speed * dt`` between two steps.
    object_speed: float = 0.05
    #: The control period, seconds: the time that passes in the world between two steps.
    dt: float = 0.04
    #: Radius of the "circle" path, metres.
    motion_radius: float = 0.05
    #: "random-walk": diffusion of the heading, rad per sqrt(second).
    walk_turn: float = 1.0

    def __post_init__(self) -> None:
        # JSON round trips give lists; keep tuples so configs compare equal.
        self.action_scale = tuple(float(a) for a in self.action_scale)  # type: ignore[assignment]
        self.spawn_region = tuple(float(a) for a in self.spawn_region)  # type: ignore[assignment]
        self.reach = tuple(float(a) for a in self.reach)  # type: ignore[assignment]
        if self.colour is not None:
            self.colour = tuple(float(c) for c in self.colour)  # type: ignore[assignment]
        if self.cube_sizes is not None:
            self.cube_sizes = tuple(float(c) for c in self.cube_sizes)  # type: ignore
        if self.second_colour is not None:
            self.second_colour = tuple(float(c) for c in self.second_colour)  # type: ignore
        if isinstance(self.randomise, str):
            self.randomise = tuple(f for f in self.randomise.split(",") if f)
        self.randomise = tuple(str(f) for f in self.randomise)
        self.validate()

    def _check_view(self) -> None:
        """ConfigError when the view, at the object's centre, does not reach the largest offset
        the clamp lets the object have from the view centre (``action_scale``): the object
        could then leave the image."""
        tan = np.tan(np.radians(self.fov_deg) / 2)
        aspect = self.width / self.height
        half_h = (self.camera_height - CUBE_HALF) * tan
        half_w = half_h * aspect
        ax, ay = self.action_scale
        if half_h >= ax and half_w >= ay:
            return
        lowest = max(ax / tan, ay / (tan * aspect)) + CUBE_HALF
        raise ConfigError(
            f"camera_height: {self.camera_height:g} m sees ±{half_h:.2f} x ±{half_w:.2f} m at "
            f"the object, less than the clamp's largest offset action_scale ±{ax:g} x ±{ay:g} m "
            f"(the object could leave the {self.width}x{self.height} image): at least "
            f"{lowest:.3f} m, or a smaller action_scale")

    def validate(self) -> None:
        """Raise ConfigError (one line, expected vs found) for an invalid option."""
        require(isinstance(self.width, int) and self.width >= 8,
                f"width: expected an integer >= 8, found {self.width!r}")
        require(isinstance(self.height, int) and self.height >= 8,
                f"height: expected an integer >= 8, found {self.height!r}")
        require(self.observation in OBSERVATIONS,
                f"observation: expected one of {', '.join(OBSERVATIONS)}, "
                f"found {self.observation!r}")
        require(isinstance(self.locator, str) and bool(self.locator),
                f"locator: expected a locator name, found {self.locator!r}")
        require(self.motion in MOTIONS,
                f"motion: expected one of {', '.join(MOTIONS)}, found {self.motion!r}")
        require(self.renderer in RENDERERS,
                f"renderer: expected one of {', '.join(RENDERERS)}, found {self.renderer!r}")
        require(self.arm_mesh in ARM_MESHES,
                f"arm_mesh: expected one of {', '.join(ARM_MESHES)}, found {self.arm_mesh!r}")
        unknown = [f for f in self.randomise if f not in FACTORS]
        require(not unknown, f"randomise: expected factors among {', '.join(FACTORS)}, "
                             f"found {', '.join(map(repr, unknown))}")
        parse_objects(self.object_spec, self.object_scale)
        if self.second_object is not None:
            parse_objects(self.second_object, self.object_scale)
        parse_table(self.table)
        if self.cube_sizes is not None:
            lo, hi = self.cube_sizes if len(self.cube_sizes) == 2 else (0.0, -1.0)
            require(0.002 <= lo <= hi <= 0.15,
                    f"cube_sizes: expected (smallest, largest) sides in 0.002-0.15 m, "
                    f"found {self.cube_sizes!r}")
            require(self.object_spec == "cube",
                    f"cube_sizes: sizes the cube only, but object is {self.object_spec!r}")
        require(isinstance(self.distractors, int) and 0 <= self.distractors <= MAX_DISTRACTORS,
                f"distractors: expected an integer 0-{MAX_DISTRACTORS}, found {self.distractors!r}")
        for name in ("colour", "second_colour"):
            value = getattr(self, name)
            require(value is None or (len(value) == 3 and all(0.0 <= c <= 1.0 for c in value)),
                    f"{name}: expected None or 3 values in [0, 1], found {value!r}")
        require(isinstance(self.max_episode_steps, int) and self.max_episode_steps >= 1,
                f"max_episode_steps: expected an integer >= 1, found {self.max_episode_steps!r}")
        require(len(self.action_scale) == 2 and all(a > 0 for a in self.action_scale),
                f"action_scale: expected two positive values, found {self.action_scale!r}")
        require(0.1 <= self.camera_height <= 0.8,
                f"camera_height: expected 0.1-0.8 m, found {self.camera_height!r}")
        require(10.0 <= self.fov_deg <= 150.0,
                f"fov_deg: expected 10-150 degrees, found {self.fov_deg!r}")
        self._check_view()
        x0, x1, y0, y1 = self.spawn_region if len(self.spawn_region) == 4 else (1, 0, 1, 0)
        require(len(self.spawn_region) == 4 and x0 <= x1 and y0 <= y1,
                f"spawn_region: expected (x_min, x_max, y_min, y_max), found {self.spawn_region!r}")
        require(len(self.reach) == 2 and 0 <= self.reach[0] < self.reach[1],
                f"reach: expected (min, max) with 0 <= min < max, found {self.reach!r}")
        require(self.label_centre in LABEL_CENTRES,
                f"label_centre: expected one of {', '.join(LABEL_CENTRES)}, "
                f"found {self.label_centre!r}")
        require(self.centred_tolerance > 0,
                f"centred_tolerance: expected > 0, found {self.centred_tolerance!r}")
        require(isinstance(self.ik_iterations, int) and self.ik_iterations >= 1,
                f"ik_iterations: expected an integer >= 1, found {self.ik_iterations!r}")
        require(self.object_motion in OBJECT_MOTIONS,
                f"object_motion: expected one of {', '.join(OBJECT_MOTIONS)}, "
                f"found {self.object_motion!r}")
        require(np.isfinite(self.object_speed) and self.object_speed >= 0,
                f"object_speed: expected a speed >= 0 m/s, found {self.object_speed!r}")
        require(np.isfinite(self.dt) and self.dt > 0,
                f"dt: expected a control period > 0 s, found {self.dt!r}")
        require(np.isfinite(self.motion_radius) and self.motion_radius > 0,
                f"motion_radius: expected > 0 m, found {self.motion_radius!r}")
        require(np.isfinite(self.walk_turn) and self.walk_turn >= 0,
                f"walk_turn: expected >= 0, found {self.walk_turn!r}")
        require(self.settle_steps >= 1, f"settle_steps: expected >= 1, found {self.settle_steps!r}")

    @property
    def object_spec(self) -> str:
        """What the target is drawn from: ``object``, or the ``train`` pool when "objects" is
        randomised and ``object`` is the default cube (another single object is an error)."""
        if "objects" not in self.randomise or parse_objects(self.object).is_set:
            return self.object
        if self.object != "cube":
            raise ConfigError(
                f"randomise objects draws the target from a set, but object names one object "
                f"({self.object!r}): name a set (e.g. primitives,random-train) or drop 'objects'"
            )
        return "train"

    @property
    def randomises_look(self) -> bool:
        """Whether anything besides the objects' shapes is drawn per episode."""
        return bool(set(self.randomise) - {"objects"}) or self.table in TABLE_SETS

    @property
    def second_colour_or_default(self) -> tuple[float, float, float] | None:
        """The second object's configured colour (blue for a cube given None)."""
        if self.second_colour is None and self.second_object == "cube":
            return BLUE
        return self.second_colour
