"""The PyBullet world: a Franka Panda on a table, its wrist camera frame, and the objects.

Geometry (metres, world frame): the table (``table/table.urdf``, turned 90 degrees so its long
side runs along y) has its top at z = 0.625 and spans x in [-0.05, 0.95], y in [-0.75, 0.75].
The Panda stands on it at the origin (``useFixedBase``). The end effector is the grasp frame
(``panda_grasptarget``), held ``camera_height`` above the table top, pointing straight down with
its x axis along world +x; the camera sits there. With the fixed orientation the image's right
is world -y and its top world +x. The arm reaches the annulus ``reach`` around its base at
that height (IK residual < 1 mm); objects spawn inside it (``spawn_region``).
"""

from __future__ import annotations

import hashlib
import os
import re
import tempfile
from pathlib import Path

import numpy as np
import pybullet_data

from retinakit.sim._bullet import p
from retinakit.sim.appearance import Look, TableLook
from retinakit.sim.centre import centre_offset
from retinakit.sim.config import HandEyeConfig
from retinakit.sim.objects import (
    BLUE,
    CUBE_HALF,
    ObjectDraw,
    ObjectSource,
    body_aabb,
    load_object,
    own_colours,
    parse_objects,
    remove_object,
)
from retinakit.sim.textures import cloth_mesh, is_procedural

TABLE_TOP = 0.625
TABLE_POSITION = (0.45, 0.0, 0.0)
BASE_POSITION = (0.0, 0.0, TABLE_TOP)
#: The gripper points down (world -z) with its x axis along world +x.
DOWN = p.getQuaternionFromEuler([np.pi, 0.0, 0.0])
ARM_JOINTS = tuple(range(7))
FINGER_JOINTS = (9, 10)
#: A comfortable elbow-up pose near the workspace; IK's null space pulls towards it.
REST_POSE = (0.0, -0.3, 0.0, -2.2, 0.0, 2.0, np.pi / 4)
LOWER = (-2.9671, -1.8326, -2.9671, -3.1416, -2.9671, -0.0873, -2.9671)
UPPER = (2.9671, 1.8326, 2.9671, 0.0, 2.9671, 3.8223, 2.9671)
#: Light damping: with a good seed the solver converges in one call.
IK_DAMPING = [1e-3] * 9
MAX_FORCES = (87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0)
#: Height of a table cloth (textures.py) above the table top. Mesa's EGL depth buffer resolves
#: ~0.3 mm at the table, so less than this flickers with the table top; the objects' lowest
#: 2 mm sink into it, which the camera looking down cannot see (labels are unchanged).
CLOTH_LIFT = 2e-3
#: Where unused cloths wait: below the table, beyond the far plane.
CLOTH_HIDDEN = [0.0, 0.0, -10.0]
PANDA_URDF = "franka_panda/panda.urdf"
#: The look-alike task's marks (``_make_marks``): a checker of MARK_CELLS x MARK_CELLS cells
#: over MARK_FRACTION of the object's width (a 5 cm cube: 1 cm cells, ~3 px at 320x200, under
#: one pixel of a 76x42 downscale), its two colours and their mean for the distractors' mark.
MARK_CELLS = 3
MARK_FRACTION = 0.6
MARK_LIGHT = (0.95, 0.95, 0.95)
MARK_DARK = (0.05, 0.05, 0.05)
MARK_HALF_THICKNESS = 5e-4


def arm_urdf(arm_mesh: str) -> str:
    """The Panda URDF to load: pybullet_data's own ("visual"), or a copy whose visual meshes
    are the collision meshes ("collision"; see ``HandEyeConfig.arm_mesh``).

    The copy is written once per pybullet_data version into the temp directory (atomically, so
    parallel collect workers can race), with absolute mesh paths so it loads from anywhere.
    """
    if arm_mesh == "visual":
        return PANDA_URDF
    data = Path(pybullet_data.getDataPath())
    source = (data / PANDA_URDF).read_text()
    text = re.sub(r"meshes/visual/(\w+)\.obj", r"meshes/collision/\1.obj", source)
    text = text.replace("package://meshes/", f"{data / 'franka_panda' / 'meshes'}/")
    digest = hashlib.sha256(text.encode()).hexdigest()[:12]
    path = Path(tempfile.gettempdir()) / f"retinakit-panda-collision-{digest}.urdf"
    if not path.exists():
        scratch = path.with_suffix(f".{os.getpid()}.tmp")
        scratch.write_text(text)
        os.replace(scratch, path)
    return str(path)


class Scene:
    """Builds the world in a PyBullet client and moves the arm.

    Objects: ``objects[0]`` is the target (what the oracle, the reward and the clamp follow),
    ``objects[1]`` the optional second object; ``draws[i]`` is what each one is (drawn per
    episode from its :class:`~retinakit.sim.objects.ObjectSource`). :meth:`apply_look` sets an
    episode's colours, table top and camera height (``appearance.py``).
    """

    def __init__(self, client: int, config: HandEyeConfig) -> None:
        self.client = client
        self.config = config
        c = {"physicsClientId": client}
        p.setAdditionalSearchPath(pybullet_data.getDataPath(), **c)
        p.setGravity(0, 0, -9.81, **c)
        self._load_world()
        self.ee_height = TABLE_TOP + config.camera_height
        self.sources: list[ObjectSource] = [parse_objects(config.object_spec, config.object_scale)]
        #: The configured colour of each object (None: the object's own, or its default).
        self.colours: list[tuple[float, float, float] | None] = [config.colour]
        if config.second_object is not None:
            self.sources.append(parse_objects(config.second_object, config.object_scale))
            self.colours.append(config.second_colour_or_default)
        #: Index of the first look-alike distractor (``config.distractors`` of them follow).
        self.first_distractor = len(self.sources)
        for _ in range(config.distractors):
            self.sources.append(parse_objects(config.object_spec, config.object_scale))
            self.colours.append(config.colour)
        #: The mark bodies on each object's top (look-alike task), made with the object.
        self.marks: list[list[int]] = [[] for _ in self.sources]
        self.objects: list[int] = [-1] * len(self.sources)
        self.draws: list[ObjectDraw | None] = [None] * len(self.sources)
        #: Each object's own link colours, restored when a look keeps them.
        self._own_rgba: list[list[tuple[int, list[float]]]] = [[] for _ in self.sources]
        self.centres = np.zeros((len(self.sources), 3))
        self.look = Look(colours=(None,) * len(self.sources))
        self._cloths: dict[str, int] = {}
        self._cloth_shown: str | None = None
        self.reset_arm()

    def _load_world(self) -> None:
        c = {"physicsClientId": self.client}
        self.table = p.loadURDF(
            "table/table.urdf", TABLE_POSITION, p.getQuaternionFromEuler([0, 0, np.pi / 2]),
            useFixedBase=True, **c,
        )
        self.arm = p.loadURDF(arm_urdf(self.config.arm_mesh), BASE_POSITION, useFixedBase=True,
                              **c)
        self.ee_link = next(
            j for j in range(p.getNumJoints(self.arm, **c))
            if p.getJointInfo(self.arm, j, **c)[12] == b"panda_grasptarget"
        )

    def reload(self) -> None:
        """Remove and load every body again, keeping joints, object poses and the look.

        Needed when the EGL plugin is loaded after the scene was built: the plugin only sees
        visual shapes created after it.
        """
        c = {"physicsClientId": self.client}
        q = self.joint_positions()
        poses = [p.getBasePositionAndOrientation(b, **c) if b >= 0 else None
                 for b in self.objects]
        for body in (self.table, self.arm, *self._cloths.values(),
                     *[b for b in self.objects if b >= 0], *sum(self.marks, [])):
            p.removeBody(body, **c)
        self.marks = [[] for _ in self.marks]
        self._cloths, self._cloth_shown = {}, None
        self.objects = [-1] * len(self.objects)  # ids are reused: never remove these again
        self._load_world()
        self.reset_arm()
        self._set_joints(q)
        for i, draw in enumerate(self.draws):
            if draw is None:
                continue
            self._load(i, draw)
            p.resetBasePositionAndOrientation(self.objects[i], *poses[i], **c)
            self._place_marks(i)
        self.apply_look(self.look)

    # ------------------------------------------------------------------ objects
    def _load(self, index: int, draw: ObjectDraw) -> None:
        if self.objects[index] >= 0:
            remove_object(self.objects[index], self.client)
        body = load_object(draw, self.client)
        self.objects[index] = body
        self.draws[index] = draw
        self._own_rgba[index] = own_colours(draw, body, self.client)
        self._make_marks(index)

    def _make_marks(self, index: int) -> None:
        """The look-alike task's marks (``config.distractors`` > 0): the target gets a
        ``MARK_CELLS`` x ``MARK_CELLS`` black-and-white checker, each distractor a plain grey
        square of the checker's mean colour, both ``MARK_FRACTION`` of the object's width.
        Visual-only bodies (no collision, no mass), placed by :meth:`_place_marks`."""
        c = {"physicsClientId": self.client}
        for body in self.marks[index]:
            p.removeBody(body, **c)
        self.marks[index] = []
        if not self.config.distractors or 0 < index < self.first_distractor:
            return
        lo, hi = body_aabb(self.objects[index], self.client)
        side = MARK_FRACTION * float(min(hi[0] - lo[0], hi[1] - lo[1]))
        if index == 0:
            cell = side / MARK_CELLS
            colours = [MARK_LIGHT if (i + j) % 2 == 0 else MARK_DARK
                       for i in range(MARK_CELLS) for j in range(MARK_CELLS)]
            halves = [[cell / 2, cell / 2, MARK_HALF_THICKNESS]] * len(colours)
        else:
            light = (MARK_CELLS * MARK_CELLS + 1) // 2 / (MARK_CELLS * MARK_CELLS)
            grey = tuple(light * a + (1 - light) * b  # the checker's mean: 5 light cells of 9
                         for a, b in zip(MARK_LIGHT, MARK_DARK, strict=True))
            colours, halves = [grey], [[side / 2, side / 2, MARK_HALF_THICKNESS]]
        for colour, half in zip(colours, halves, strict=True):
            visual = p.createVisualShape(p.GEOM_BOX, halfExtents=half,
                                         rgbaColor=[*colour, 1.0], **c)
            self.marks[index].append(p.createMultiBody(0.0, -1, visual, [0, 0, -1], **c))

    def _place_marks(self, index: int) -> None:
        """Lay an object's marks on its top face, turned with the object's yaw."""
        if not self.marks[index]:
            return
        c = {"physicsClientId": self.client}
        body = self.objects[index]
        lo, hi = body_aabb(body, self.client)
        _, orn = p.getBasePositionAndOrientation(body, **c)
        yaw = p.getEulerFromQuaternion(orn)[2]
        rot = np.array([[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]])
        centre = self.centres[index][:2]
        z = float(hi[2]) + MARK_HALF_THICKNESS
        flat = p.getQuaternionFromEuler([0.0, 0.0, yaw])
        n = MARK_CELLS if len(self.marks[index]) > 1 else 1
        side = MARK_FRACTION * float(min(hi[0] - lo[0], hi[1] - lo[1])) if n > 1 else 0.0
        for k, mark in enumerate(self.marks[index]):
            i, j = divmod(k, n)
            offset = (np.array([i, j]) - (n - 1) / 2) * (side / n) if n > 1 else np.zeros(2)
            xy = centre + rot @ offset
            p.resetBasePositionAndOrientation(mark, [xy[0], xy[1], z], flat, **c)

    def _colour(self, index: int, colour: tuple[float, float, float] | None) -> None:
        """Paint every link of an object, or restore its own colours (None)."""
        c = {"physicsClientId": self.client}
        body = self.objects[index]
        if colour is None:
            for link, rgba in self._own_rgba[index]:
                p.changeVisualShape(body, link, rgbaColor=rgba, **c)
            return
        for link in range(-1, p.getNumJoints(body, **c)):
            p.changeVisualShape(body, link, rgbaColor=[*colour, 1.0], **c)

    def _place(self, index: int, xy: np.ndarray, yaw: float) -> None:
        """Put an object on the table top at (x, y) (its box centre) and record its centre by
        the configured label convention (``label_centre``, ``centre.py``)."""
        c = {"physicsClientId": self.client}
        body = self.objects[index]
        draw = self.draws[index]
        orn = p.getQuaternionFromEuler([draw.roll, 0.0, yaw])
        p.resetBasePositionAndOrientation(body, [xy[0], xy[1], 1.0], orn, **c)
        lo, hi = body_aabb(body, self.client)
        dz = TABLE_TOP - lo[2] + 1e-4
        base = np.array([xy[0], xy[1], 1.0 + dz])
        p.resetBasePositionAndOrientation(body, base.tolist(), orn, **c)
        if draw.kind == "cube":
            self.centres[index] = base
        else:
            lo, hi = body_aabb(body, self.client)
            centre = (lo + hi) / 2
            # Centre the mesh's bounding box on the spawn point, so (x, y) is what we drew.
            base[:2] += xy - centre[:2]
            p.resetBasePositionAndOrientation(body, base.tolist(), orn, **c)
            lo, hi = body_aabb(body, self.client)
            self.centres[index] = (lo + hi) / 2
            self.centres[index][:2] += centre_offset(draw, orn, self.config.label_centre)
        self._place_marks(index)

    def spawn(self, rng: np.random.Generator) -> None:
        """Draw and place the objects uniformly in the spawn region (the second one >= 0.12 m
        from the target). A single object is loaded once; a set draws a member per episode."""
        x0, x1, y0, y1 = self.config.spawn_region
        placed: list[np.ndarray] = []
        sized = self._draw_cube(rng)
        for i, source in enumerate(self.sources):
            if sized is not None and (i == 0 or i >= self.first_distractor):
                self._load(i, sized)  # the look-alikes are the target's size too
            elif self.objects[i] < 0 or source.is_set:
                self._load(i, source.draw(rng))
            for _ in range(100):
                xy = np.array([rng.uniform(x0, x1), rng.uniform(y0, y1)])
                if all(np.linalg.norm(xy - q) >= 0.12 for q in placed):
                    break
            yaw = float(rng.uniform(-np.pi, np.pi)) if self.config.random_yaw else 0.0
            self._place(i, xy, yaw)
            placed.append(xy)

    def _draw_cube(self, rng: np.random.Generator) -> ObjectDraw | None:
        """The episode's cube when ``cube_sizes`` draws its side (log-uniform), else None;
        named "cube <side in m>" so a dataset's labels/object say how large it was."""
        if self.config.cube_sizes is None:
            return None
        lo, hi = self.config.cube_sizes
        side = float(np.exp(rng.uniform(np.log(lo), np.log(hi))))
        return ObjectDraw(f"cube {side:.4f}", "cube", scale=side / (2 * CUBE_HALF),
                          default_colour=BLUE, family="cube")

    def move_target_to(self, xy: np.ndarray) -> None:
        """Slide the target over the table top to centre (x, y), keeping its height and
        orientation (a moving target, ``motion.py``)."""
        c = {"physicsClientId": self.client}
        body = self.objects[0]
        delta = np.asarray(xy, dtype=np.float64)[:2] - self.centres[0][:2]
        position, orientation = p.getBasePositionAndOrientation(body, **c)
        moved = [position[0] + delta[0], position[1] + delta[1], position[2]]
        p.resetBasePositionAndOrientation(body, moved, orientation, **c)
        self.centres[0][:2] += delta
        self._place_marks(0)

    # ------------------------------------------------------------------ the look
    def apply_look(self, look: Look) -> None:
        """An episode's colours, table top and camera height (call after :meth:`spawn`)."""
        self.look = look
        for i in range(len(self.objects)):
            drawn = look.colours[i] if i < len(look.colours) else None
            draw = self.draws[i]
            colour = drawn or self.colours[i] or (draw.default_colour if draw else None)
            if self.objects[i] >= 0:
                self._colour(i, colour)
        self._show_table(look.table)
        self.ee_height = TABLE_TOP + self.config.camera_height + look.camera_offset

    def _show_table(self, table: TableLook) -> None:
        """Show one cloth on the table top (none for the default wood); see textures.py."""
        c = {"physicsClientId": self.client}
        key = "" if table.kind == "default" else (table.texture or "flat")
        if key and key not in self._cloths:
            mesh = str(cloth_mesh(Path(table.texture) if table.texture else None))
            visual = p.createVisualShape(p.GEOM_MESH, fileName=mesh, **c)
            self._cloths[key] = p.createMultiBody(0.0, -1, visual, CLOTH_HIDDEN, **c)
        if self._cloth_shown is not None and self._cloth_shown != key:
            if is_procedural(self._cloth_shown):
                # a texture generated for one episode is not seen again: free its body rather
                # than keep one per episode
                p.removeBody(self._cloths.pop(self._cloth_shown), **c)
            else:
                p.resetBasePositionAndOrientation(self._cloths[self._cloth_shown], CLOTH_HIDDEN,
                                                  [0, 0, 0, 1], **c)
            self._cloth_shown = None
        if key:
            p.resetBasePositionAndOrientation(self._cloths[key], [0, 0, TABLE_TOP + CLOTH_LIFT],
                                              [0, 0, 0, 1], **c)
            rgba = [*table.colour, 1.0] if table.kind == "colour" else [1, 1, 1, 1]
            p.changeVisualShape(self._cloths[key], -1, rgbaColor=rgba, **c)
            self._cloth_shown = key

    @property
    def target_centre(self) -> np.ndarray:
        """World position of the target object's centre."""
        return self.centres[0]

    @property
    def target_family(self) -> str:
        """The target's shape family this episode (``ObjectDraw.family_name``)."""
        return self.draws[0].family_name if self.draws[0] is not None else ""

    @property
    def target_name(self) -> str:
        """What the target is this episode (e.g. "cube", "random_urdfs/017/017.urdf")."""
        return self.draws[0].name if self.draws[0] is not None else ""

    # ------------------------------------------------------------------ the arm
    def reset_arm(self) -> None:
        """Joints to the rest pose, fingers open, motors idle."""
        c = {"physicsClientId": self.client}
        for j, q in zip(ARM_JOINTS, REST_POSE, strict=True):
            p.resetJointState(self.arm, j, q, 0.0, **c)
        for j in FINGER_JOINTS:
            p.resetJointState(self.arm, j, 0.04, 0.0, **c)
        p.setJointMotorControlArray(self.arm, list(ARM_JOINTS), p.POSITION_CONTROL,
                                    targetPositions=list(REST_POSE), forces=list(MAX_FORCES), **c)
        p.setJointMotorControlArray(self.arm, list(FINGER_JOINTS), p.POSITION_CONTROL,
                                    targetPositions=[0.04, 0.04], forces=[20.0, 20.0], **c)

    def ee_pose(self) -> tuple[np.ndarray, tuple[float, ...]]:
        """World position and orientation (quaternion) of the grasp frame."""
        state = p.getLinkState(self.arm, self.ee_link, computeForwardKinematics=True,
                               physicsClientId=self.client)
        return np.asarray(state[4]), state[5]

    def joint_positions(self) -> np.ndarray:
        states = p.getJointStates(self.arm, list(ARM_JOINTS), physicsClientId=self.client)
        return np.array([s[0] for s in states])

    def _set_joints(self, q) -> None:
        for j in ARM_JOINTS:
            p.resetJointState(self.arm, j, q[j], 0.0, physicsClientId=self.client)

    def solve_ik(self, target: np.ndarray) -> tuple[np.ndarray, float]:
        """Iterated IK from a seed pose; leaves the arm at the solution.

        The seed is the rest pose turned about the base towards the target (joint 1 = the
        target's azimuth, joint 7 compensating so the hand keeps its yaw): from there
        calculateInverseKinematics (lightly damped) converges in one round to an elbow-up
        solution, and the solution depends on the target only, not on the arm's history.
        Further rounds (from the joints the last one reached) run until the reached position
        is within ``ik_tolerance``. Returns (joint positions, distance reached-to-target).
        """
        cfg = self.config
        azimuth = float(np.arctan2(target[1], target[0]))
        seed = list(REST_POSE)
        seed[0] = azimuth
        seed[6] = REST_POSE[6] + azimuth
        self._set_joints(np.clip(seed, LOWER, UPPER))
        err = np.inf
        q = np.asarray(seed)
        for _ in range(cfg.ik_iterations):
            q = np.asarray(p.calculateInverseKinematics(
                self.arm, self.ee_link, target.tolist(), DOWN, jointDamping=IK_DAMPING,
                maxNumIterations=20, residualThreshold=1e-5, physicsClientId=self.client,
            )[:7])
            q = np.clip(q, LOWER, UPPER)
            self._set_joints(q)
            err = float(np.linalg.norm(self.ee_pose()[0] - target))
            if err < cfg.ik_tolerance:
                break
        return q, err

    def move_to(self, target: np.ndarray) -> float:
        """Move the grasp frame to ``target`` (teleport or simulate); returns the reached
        pose's distance from the target."""
        if self.config.motion == "teleport":
            _, err = self.solve_ik(target)
            return err
        c = {"physicsClientId": self.client}
        start = self.joint_positions()
        goal, _ = self.solve_ik(target)
        self._set_joints(start)  # IK moved the joints: put them back, then drive there
        p.setJointMotorControlArray(self.arm, list(ARM_JOINTS), p.POSITION_CONTROL,
                                    targetPositions=goal.tolist(), forces=list(MAX_FORCES), **c)
        for _ in range(self.config.settle_steps):
            p.stepSimulation(**c)
            states = p.getJointStates(self.arm, list(ARM_JOINTS), **c)
            q = np.array([s[0] for s in states])
            qd = np.array([s[1] for s in states])
            if np.max(np.abs(q - goal)) < 2e-3 and np.max(np.abs(qd)) < 1e-2:
                break
        return float(np.linalg.norm(self.ee_pose()[0] - target))

    def clamp_target(self, target_xy: np.ndarray) -> np.ndarray:
        """The reachable point within ``action_scale`` of the target object nearest the
        request: alternate projections onto the reach annulus and the box around the object,
        ending with the box (the object must stay in view)."""
        scale = np.asarray(self.config.action_scale)
        centre = self.target_centre[:2]
        lo_r, hi_r = self.config.reach
        xy = np.asarray(target_xy, dtype=np.float64)
        for _ in range(4):
            r = float(np.hypot(xy[0], xy[1]))
            if r > hi_r:
                xy = xy * (hi_r / r)
            elif r < lo_r:
                xy = xy * (lo_r / max(r, 1e-9)) if r > 1e-9 else np.array([lo_r, 0.0])
            xy = np.clip(xy, centre - scale, centre + scale)
        return xy
