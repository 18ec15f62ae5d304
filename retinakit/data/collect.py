"""``retinakit collect``: the paper's dataset of full-size camera images and their labels.

Random-noise exploration: each episode starts from a fresh ``reset`` (random object and end
effector, the object in view) and then takes ``episode_length - 1`` actions drawn from the
agent's noise process (Gaussian, sigma ``noise_sigma``, clipped to [-1, 1]). Every state
reached is one sample: the camera image and its labels (oracle (u, v), end effector (x, y),
object position, episode and step index, whether the episode was guided, the camera's view
matrix).

Guided episodes (``policy``: a trained dynamics agent): a seeded ``policy_fraction`` of the
episodes follow the agent's action on the oracle state plus Gaussian noise of sigma
``policy_noise_sigma``. Random exploration rarely puts the object near the image centre
(about 1 sample in 14 within 0.2 of it), which is where an agent spends every step after its
first move; guided episodes fill that region, so a vision model trained on them sees the
states it will be asked about (the idea of DAgger, Ross et al. 2011, with the oracle labels).

Reproducibility: episode ``e`` is seeded from ``SeedSequence(seed, spawn_key=(e,))`` alone,
so a sample's content depends only on (seed, sample index): any number of workers, or an
interrupted run resumed with ``--resume``, gives the same file contents. Workers are processes
(one PyBullet DIRECT client each: local processes, or Ray actors with ``backend=ray``, see
:mod:`retinakit.backends`) producing whole episodes; the main process writes them in
order, one block per episode (long episodes in blocks of ``BLOCK_SAMPLES``), records
``rows_done`` and flushes after each (:func:`~retinakit.artifacts.checkpoint`: a SIGKILL at any
moment leaves a file ``--resume`` continues, or restarts with a warning when it is damaged);
at most ``2 * workers`` blocks are in flight, so memory stays flat whatever ``n``. A block
that starts mid-episode replays the episode's earlier moves without rendering (teleport IK
depends on the target only, so the replay is exact).

Writing goes through a *sink* (:class:`ImageSink` here): ``kind``, ``open(file, resumed)``,
``write_block(file, block)``, ``close(file)`` and optionally ``check(file)``. A sink that turns
each block into cortical images (``collect --retina``: :class:`retinakit.data.convert.CorticalSink`)
replaces it without touching the loop.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import h5py
import numpy as np

from retinakit.artifacts import (
    ArtifactWriter,
    OnExisting,
    append_compressed_rows,
    append_rows,
    checkpoint,
    compress_row,
    create_rows,
    finished_run,
    guard_output,
    on_existing_of,
    parent_record,
    rows_intact,
    truncate_rows,
)
from retinakit.backends import Backend, ordered_map, prepare, with_backend
from retinakit.config import config_to_dict, require
from retinakit.errors import ConfigError, RetinakitError
from retinakit.progress import progress_bar, terminate_as_interrupt
from retinakit.sim.centre import DEFAULT_LABEL_CENTRE
from retinakit.sim.config import ARM_MESHES, RENDERERS
from retinakit.sim.objects import check_objects
from retinakit.sim.reward import centring_reward


@dataclass
class CollectConfig:
    """Options of :func:`collect` (all but ``workers`` are stored in the artifact)."""

    #: Number of samples (images) to write.
    n: int = 1000
    #: Seed of the whole run; episode e uses SeedSequence(seed, spawn_key=(e,)).
    seed: int = 0
    #: Image width and height, pixels (the paper's 1280 x 800).
    width: int = 1280
    height: int = 800
    #: "egl", "tiny" or "auto" (EGL, TinyRenderer if that fails); recorded in the file.
    renderer: str = "auto"
    #: Target object: a built-in name (cube, duck, teddy), a URDF/OBJ/STL file, a set drawn per
    #: episode (primitives, random-train, random-test, random, mesh-objects, train) or a comma
    #: list of these; see ``retinakit.sim.objects``.
    object: str = "cube"
    #: Uniform scale of a URDF or mesh file named by ``object``.
    object_scale: float = 1.0
    #: A task variant (``retinakit.sim.tasks``: paper, small, lookalike, clutter): its preset
    #: of scene options over these.
    task: str = "paper"
    #: Which point of the object the labels follow (``retinakit.sim.centre``); recorded, so a
    #: dataset keeps its meaning (one that records none used "box").
    label_centre: str = DEFAULT_LABEL_CENTRE
    #: RGB colour (0-1) of the target; None: its own (the cube and primitives are blue).
    colour: tuple[float, float, float] | None = None
    #: Domain randomisation factors drawn per episode (objects, colours, table, light, camera;
    #: see ``retinakit.sim.appearance``).
    randomise: tuple[str, ...] = ()
    #: The table top: default, train, test, a texture name or file, or R,G,B.
    table: str = "default"
    #: Samples per episode: the reset state plus ``episode_length - 1`` noisy moves.
    episode_length: int = 10
    #: Standard deviation of the Gaussian action noise (the agent's; clipped to [-1, 1]).
    noise_sigma: float = 0.2
    #: Arm meshes drawn: "collision" (low-poly, fast) or "visual"; see HandEyeConfig.arm_mesh.
    arm_mesh: str = "collision"
    #: An ``agent`` artifact (dynamics state) that guides some episodes; None: all random.
    policy: str | None = None
    #: Fraction of the episodes the policy guides (drawn per episode from the seed).
    policy_fraction: float = 0.5
    #: Sigma of the Gaussian noise added to the policy's actions in guided episodes.
    policy_noise_sigma: float = 0.05
    #: Worker processes (does not change the contents).
    workers: int = 1

    def validate(self) -> None:
        """Raise ConfigError (one line) for an invalid option."""
        require(isinstance(self.n, int) and self.n > 0,
                f"--n: expected an integer > 0, found {self.n!r}")
        require(isinstance(self.seed, int) and self.seed >= 0,
                f"--seed: expected an integer >= 0, found {self.seed!r}")
        require(isinstance(self.width, int) and self.width >= 8,
                f"--width: expected an integer >= 8, found {self.width!r}")
        require(isinstance(self.height, int) and self.height >= 8,
                f"--height: expected an integer >= 8, found {self.height!r}")
        require(self.renderer in RENDERERS,
                f"--renderer: expected one of {', '.join(RENDERERS)}, found {self.renderer!r}")
        require(self.arm_mesh in ARM_MESHES,
                f"--arm-mesh: expected one of {', '.join(ARM_MESHES)}, found {self.arm_mesh!r}")
        require(isinstance(self.episode_length, int) and self.episode_length >= 1,
                f"--episode-length: expected an integer >= 1, found {self.episode_length!r}")
        require(self.noise_sigma >= 0, f"--noise-sigma: expected >= 0, found {self.noise_sigma!r}")
        require(isinstance(self.workers, int) and self.workers >= 1,
                f"--workers: expected an integer >= 1, found {self.workers!r}")
        require(0.0 <= self.policy_fraction <= 1.0,
                f"--policy-fraction: expected 0..1, found {self.policy_fraction!r}")
        require(self.policy_noise_sigma >= 0,
                f"--policy-noise: expected >= 0, found {self.policy_noise_sigma!r}")
        sim_config(self)  # objects, colour, randomise and table, checked by the environment

    def __post_init__(self) -> None:
        # JSON round trips (resume, configs read back) give lists; keep tuples.
        self.randomise = tuple(self.randomise)
        if self.colour is not None:
            self.colour = tuple(float(c) for c in self.colour)  # type: ignore[assignment]

    def content(self) -> dict[str, Any]:
        """The fields that determine the file's contents (stored; checked on resume)."""
        data = config_to_dict(self)
        data.pop("workers")
        scene = scene_record(sim_config(self))
        if scene:
            data["scene"] = scene  # the sets drawn from and their splits, spelled out
        return data


@dataclass
class SampleBlock:
    """Consecutive samples ``start .. start + len - 1`` (one episode, or its first part)."""

    start: int
    images: np.ndarray | None  # uint8 (k, H, W, 3); None when image_chunks holds them
    target_uv: np.ndarray    # float32 (k, 2) oracle (u, v)
    ee_xy: np.ndarray        # float32 (k, 2)
    object_xyz: np.ndarray   # float32 (k, 3)
    episode: np.ndarray      # int32 (k,)
    step: np.ndarray         # int32 (k,)
    guided: np.ndarray       # uint8 (k,) 1 where the episode followed the policy
    object: np.ndarray       # bytes (k,) what the target is (labels/object)
    action: np.ndarray       # float32 (k, 2) the move that led to each frame (labels/action)
    reward: np.ndarray       # float32 (k,) each frame's reward (labels/reward)
    view_matrix: np.ndarray  # float32 (k, 4, 4) row-major world -> camera
    renderer: str
    #: The images compressed in the worker (artifacts.compress_row), when the sink asked so.
    image_chunks: list[bytes] | None = None

    def __len__(self) -> int:
        return int(self.episode.shape[0])


class Sink(Protocol):
    """Where collected samples go (see the module docstring).

    A sink may also carry ``parents`` (list of parent records, e.g. the retina),
    ``config_extra`` (dict merged into the stored config) and ``compressed_images`` (True: the
    workers send images as :func:`~retinakit.artifacts.compress_row` chunks in
    ``SampleBlock.image_chunks``, compressed in parallel); all are optional.
    """

    kind: str

    def open(self, fh: h5py.File, resumed: bool) -> int:
        """Create the datasets (or cut them back to ``rows_done`` when resumed); returns the
        number of samples already written."""

    def check(self, fh: h5py.File) -> str | None:
        """Why a partial file cannot be resumed (e.g. :func:`~retinakit.artifacts.rows_intact`
        of its row datasets up to ``rows_done``), or None. Optional."""

    def write_block(self, fh: h5py.File, block: SampleBlock) -> None:
        """Append one block of samples."""

    def close(self, fh: h5py.File) -> None:
        """Last touches before the file is closed."""


#: Label rows (~100 bytes a sample in all) are stored uncompressed: a block rewrites the chunk
#: it ends in, which stays in place uncompressed, whereas a compressed chunk moves and its old
#: bytes, which the file on disk still points to until the next checkpoint, may be reused
#: (a SIGKILL then would leave the checkpointed rows unreadable). Images are one per chunk,
#: each written once.
#: Longest object name kept in ``labels/object`` (bytes).
OBJECT_NAME_BYTES = 64
#: ``action``: the move that led to this frame (zeros at an episode's reset frame, step 0);
#: ``reward``: the env's reward of this frame (:func:`~retinakit.sim.env.centring_reward`).
#: Both since images schema 2 (what offline-RL formats need: ``retinakit export-dataset``).
_LABELS = (("target_uv", (2,), "float32"), ("ee_xy", (2,), "float32"),
           ("object_xyz", (3,), "float32"), ("episode", (), "int32"), ("step", (), "int32"),
           ("guided", (), "uint8"), ("object", (), f"S{OBJECT_NAME_BYTES}"),
           ("action", (2,), "float32"), ("reward", (), "float32"))


def write_camera_group(fh: h5py.File, camera: dict[str, Any]) -> None:
    """Create ``/camera``: growable ``view_matrix`` rows, the projection matrix and attrs."""
    group = fh.create_group("camera")
    create_rows(group, "view_matrix", (4, 4), "float32", compression=None)  # see _LABELS
    group.create_dataset("projection_matrix", data=camera["projection_matrix"])
    for key in ("fov_deg", "near", "far", "camera_height", "table_top"):
        group.attrs[key] = camera[key]
    group.attrs["convention"] = (
        "clip = projection_matrix @ view_matrix @ [x, y, z, 1]; u = clip[0] / clip[3], "
        "v = -clip[1] / clip[3] (row-major matrices; v grows downwards)"
    )


def record_renderer(fh: h5py.File, renderer: str) -> None:
    """Record the renderer in the dataset; refuse a block made by another one (colours differ)."""
    found = str(fh.attrs.get("renderer", ""))
    if found and found != renderer:
        raise RetinakitError(
            f"{fh.filename}: renderer changed from '{found}' to '{renderer}' during "
            "the run (EGL failed in a worker?); use --renderer tiny for a uniform dataset"
        )
    fh.attrs["renderer"] = renderer


class ImageSink:
    """Writes the ``images`` artifact layout (see CONTRIBUTING.md)."""

    kind = "images"
    #: Workers compress the images (in parallel); the writer only copies the bytes.
    compressed_images = True

    def __init__(self, config: CollectConfig, camera: dict[str, Any]) -> None:
        self.config = config
        self.camera = camera

    ROWS = ("images", *(f"labels/{name}" for name, _, _ in _LABELS), "camera/view_matrix")

    def _rows(self, fh: h5py.File) -> list[h5py.Dataset]:
        return [fh[name] for name in self.ROWS]

    def check(self, fh: h5py.File) -> str | None:
        return rows_intact(fh, self.ROWS, int(fh.attrs.get("rows_done", 0)))

    def open(self, fh: h5py.File, resumed: bool) -> int:
        cfg = self.config
        if resumed and "images" in fh:
            done = int(fh.attrs.get("rows_done", 0))
            for dataset in self._rows(fh):
                truncate_rows(dataset, done)
            return done
        # One image per chunk whatever the size: reading one image decompresses one.
        create_rows(fh, "images", (cfg.height, cfg.width, 3), "uint8", rows_per_chunk=1)
        labels = fh.create_group("labels")
        for name, shape, dtype in _LABELS:
            create_rows(labels, name, shape, dtype, compression=None)  # see _LABELS
        write_camera_group(fh, self.camera)
        fh.attrs["width"] = cfg.width
        fh.attrs["height"] = cfg.height
        fh.attrs["n"] = cfg.n
        fh.attrs["episode_length"] = cfg.episode_length
        fh.attrs["rows_done"] = 0
        return 0

    def write_block(self, fh: h5py.File, block: SampleBlock) -> None:
        record_renderer(fh, block.renderer)
        if block.image_chunks is not None:
            append_compressed_rows(fh["images"], block.image_chunks, checksummed=True)
        else:
            append_rows(fh["images"], block.images)
        for name, _, _ in _LABELS:
            append_rows(fh["labels"][name], getattr(block, name))
        append_rows(fh["camera"]["view_matrix"], block.view_matrix)

    def close(self, fh: h5py.File) -> None:  # noqa: ARG002 - nothing left to write
        return None


# --------------------------------------------------------------------------------------------
# Episodes (run in workers or in-process)
# --------------------------------------------------------------------------------------------

#: Most samples per written block (and per task sent to a worker).
BLOCK_SAMPLES = 16


def episode_seeds(seed: int, episode: int) -> tuple[int, np.random.Generator]:
    """The environment seed and the action-noise generator of one episode."""
    env_seq, noise_seq = np.random.SeedSequence(seed, spawn_key=(episode,)).spawn(2)
    return int(env_seq.generate_state(1)[0]), np.random.default_rng(noise_seq)


def guided_episode(config: CollectConfig, episode: int) -> bool:
    """Whether ``episode`` follows ``config.policy``: a draw from its own seed stream (the third
    child; the first two are :func:`episode_seeds`', so random episodes are unchanged)."""
    if config.policy is None or config.policy_fraction <= 0:
        return False
    draw_seq = np.random.SeedSequence(config.seed, spawn_key=(episode,)).spawn(3)[2]
    return bool(np.random.default_rng(draw_seq).random() < config.policy_fraction)


def load_policy(config: CollectConfig) -> Any:
    """The guiding agent of ``config.policy`` (None without one); it must act on the
    dynamics state, which collect's environment observes."""
    if config.policy is None:
        return None
    from retinakit.agent import load

    agent = load(config.policy)
    require(agent.state == "dynamics" and agent.obs_dim == 4,
            f"--policy {config.policy}: expected an agent on the dynamics state [u, v, x, y], "
            f"found state {agent.state!r} with {agent.obs_dim} inputs")
    return agent


def sim_config(config: CollectConfig):
    """The environment's config for a collect run (validates the scene options)."""
    from retinakit.sim import HandEyeConfig, task_config

    # "dynamics" + oracle: steps never render; samples are rendered with render_camera(), so
    # replaying the start of an episode (a block that begins mid-episode) costs no frames.
    return task_config(HandEyeConfig(
        width=config.width, height=config.height, observation="dynamics", locator="oracle",
        renderer=config.renderer, object=config.object, object_scale=config.object_scale,
        label_centre=config.label_centre,
        colour=config.colour, randomise=config.randomise, table=config.table,
        arm_mesh=config.arm_mesh, max_episode_steps=config.episode_length,
    ), config.task)


def scene_record(sim) -> dict[str, Any]:
    """What the sets a collect draws from contain (object sets, table textures), for the
    artifact's config: the random_urdfs split rule, the texture names of a table set."""
    from retinakit.sim.appearance import TABLE_SETS
    from retinakit.sim.objects import set_descriptions
    from retinakit.sim.textures import (
        CLUTTERED_FAMILIES,
        PROCEDURAL_FAMILIES,
        PROCEDURAL_SEED0,
        TEXTURED_FAMILIES,
        texture_names,
    )

    record: dict[str, Any] = {}
    sets = set_descriptions(sim.object_spec)
    if sets:
        record["object_sets"] = sets
    table = "train" if ("table" in sim.randomise and sim.table == "default") else sim.table
    if table in TABLE_SETS:
        record["table_set"] = {"name": table, "description": TABLE_SETS[table]}
        if table in ("procedural", "textured", "cluttered"):
            families = {"procedural": PROCEDURAL_FAMILIES, "textured": TEXTURED_FAMILIES,
                        "cluttered": CLUTTERED_FAMILIES}[table]
            record["table_set"]["families"] = list(families)
            record["table_set"]["first_seed"] = PROCEDURAL_SEED0
        else:
            record["table_set"]["textures"] = texture_names(table)
    return record


def _make_env(config: CollectConfig):
    from retinakit.sim import make_env

    return make_env(sim_config(config))


def _worker_setup(config: CollectConfig) -> tuple[CollectConfig, Any, Any]:
    """What a worker process (or actor) keeps: the config, its own environment (one PyBullet
    client and EGL context) and the guiding policy."""
    return config, _make_env(config), load_policy(config)


def _worker_teardown(state: tuple[CollectConfig, Any, Any]) -> None:
    state[1].close()


def _episode_task(state: tuple[CollectConfig, Any, Any],
                  item: tuple[int, int, int, bool]) -> SampleBlock:
    config, env, policy = state
    episode, first, count, compress = item
    return run_episode(env, config, episode, first, count, compress, policy)


def _describe_block(config: CollectConfig, item: tuple[int, int, int, bool]) -> str:
    episode, first, count, _ = item
    start = episode * config.episode_length + first
    return f"episode {episode} (rows {start}-{start + count - 1})"


def run_episode(env, config: CollectConfig, episode: int, first: int, count: int,
                compress: bool = False, policy: Any = None) -> SampleBlock:
    """Samples ``first .. first + count - 1`` (steps within the episode) of one episode;
    ``compress``: return the images as compressed chunks (``SampleBlock.image_chunks``);
    ``policy``: the loaded ``config.policy`` (:func:`load_policy`), for guided episodes."""
    env_seed, noise = episode_seeds(config.seed, episode)
    guided = guided_episode(config, episode)
    if guided and policy is None:
        raise ConfigError(f"episode {episode} is guided but no policy was loaded")
    k_total = first + count
    images = np.empty((count, config.height, config.width, 3), dtype=np.uint8)
    labels = {name: np.empty((count, *shape), dtype=dtype) for name, shape, dtype in _LABELS}
    views = np.empty((count, 4, 4), dtype=np.float32)
    obs, info = env.reset(seed=env_seed)
    action = np.zeros(2, dtype=np.float32)  # the reset frame: no move led to it
    for k in range(k_total):
        if k > 0:
            if guided:
                action = policy.act(obs) + noise.normal(0.0, config.policy_noise_sigma, size=2)
            else:
                action = noise.normal(0.0, config.noise_sigma, size=2)
            action = np.clip(action, -1.0, 1.0)
            obs, _, _, _, info = env.step(action.astype(np.float32))
        if k < first:
            continue
        i = k - first
        images[i] = env.render_camera()
        labels["target_uv"][i] = info["oracle_uv"]
        labels["ee_xy"][i] = info["ee_xy"]
        labels["object_xyz"][i] = info["object_xyz"]
        labels["episode"][i] = episode
        labels["step"][i] = k
        labels["guided"][i] = guided
        labels["object"][i] = info["object"].encode()[:OBJECT_NAME_BYTES]
        labels["action"][i] = action
        labels["reward"][i] = centring_reward(info["oracle_uv"])
        views[i] = env.camera.matrices()["view_matrix"]
    # compressed and checksummed here, in the worker: the writer only copies the bytes
    chunks = [compress_row(image, checksum=True) for image in images] if compress else None
    return SampleBlock(start=episode * config.episode_length + first,
                       images=None if compress else images, image_chunks=chunks,
                       view_matrix=views, renderer=env.renderer, **labels)


def _episode_plan(config: CollectConfig, done: int) -> list[tuple[int, int, int]]:
    """(episode, first step, count) of every block still to write, in order: whole episodes,
    split into blocks of at most BLOCK_SAMPLES so long episodes do not fill memory."""
    length = config.episode_length
    plan = []
    index = done
    while index < config.n:
        episode, first = divmod(index, length)
        count = min(length - first, config.n - index, BLOCK_SAMPLES)
        plan.append((episode, first, count))
        index += count
    return plan


def camera_description(config: CollectConfig) -> dict[str, Any]:
    """Fixed camera parameters stored under /camera (computed without a PyBullet client)."""
    from retinakit.sim import HandEyeConfig
    from retinakit.sim.camera import FAR, NEAR
    from retinakit.sim.scene import TABLE_TOP

    sim = HandEyeConfig(width=config.width, height=config.height)
    f = 1.0 / np.tan(np.radians(sim.fov_deg) / 2)
    aspect = config.width / config.height
    # PyBullet's computeProjectionMatrixFOV, row-major.
    projection = np.array([
        [f / aspect, 0, 0, 0],
        [0, f, 0, 0],
        [0, 0, (FAR + NEAR) / (NEAR - FAR), 2 * FAR * NEAR / (NEAR - FAR)],
        [0, 0, -1, 0],
    ])
    return {"projection_matrix": projection, "fov_deg": sim.fov_deg, "near": NEAR, "far": FAR,
            "camera_height": sim.camera_height, "table_top": TABLE_TOP}


def collect(config: CollectConfig, out: Path, resume: bool = False, *,
            on_existing: OnExisting | str | None = None,
            sink: Sink | None = None,
            on_block: Callable[[int], None] | None = None,
            progress: bool = True,
            backend: Backend | None = None) -> Path:
    """Write ``config.n`` samples to ``out`` (an ``images`` artifact); returns ``out``.

    ``resume=True`` continues ``out.partial`` left by an interrupted run with the same
    options (on either backend); ``on_existing`` (:class:`~retinakit.artifacts.OnExisting`)
    says what happens to an existing ``out`` or partial file otherwise (default: refused, in
    one line). ``on_block(rows_done)`` is called after each block is flushed
    (tests use it to interrupt). ``sink`` replaces the image writer (see the module docstring).
    ``backend``: where the episodes run (:mod:`retinakit.backends`; default local,
    ``config.workers`` processes); recorded in the config, it never changes the rows.
    """
    config.validate()
    mode = on_existing_of(on_existing, resume=resume)
    backend = prepare(backend)
    out = Path(out)
    if out.is_dir():
        raise ConfigError(f"--out {out}: is a folder (expected a file path such as images.h5)")
    sink = sink if sink is not None else ImageSink(config, camera_description(config))
    stored = with_backend({**config.content(), **getattr(sink, "config_extra", {})}, backend)
    parents = list(getattr(sink, "parents", []))
    if config.policy is not None:
        load_policy(config)  # a bad --policy fails here, in one line, before any work
        parents.append(parent_record(config.policy))
    # the config as stored, the sink's part included (collect --retina records its retina)
    if mode is OnExisting.RESUME and finished_run(out, sink.kind, stored, parents=parents):
        return out  # finished already: nothing to resume
    guard_output(out, mode, resumable=True)  # before any work: a refusal costs nothing
    # a file that does not load or does not fit the view fails here too
    scene = sim_config(config)
    check_objects(scene.object_spec, config.object_scale, view=scene)
    # a sink's companion files (collect --retina --also-downscale) open first and close
    # (complete) before the main file, so a complete main file means complete companions
    companions = getattr(sink, "companions", None)
    with (companions(stored, parents, mode) if companions else contextlib.nullcontext()), \
            ArtifactWriter(out, sink.kind, config=stored, seed=config.seed,
                           parents=parents, resumable=True, on_existing=mode,
                           check=getattr(sink, "check", None)) as writer:
        fh = writer.file
        assert fh is not None
        done = sink.open(fh, writer.resumed)
        checkpoint(fh, rows_done=done)  # the layout (or the rows cut back to) is durable
        plan = _episode_plan(config, done)
        with terminate_as_interrupt(), progress_bar(
            config.n, "collect", unit="img", completed=done, disable=not progress
        ) as bar:
            compress = getattr(sink, "compressed_images", False)
            for block in _blocks(config, plan, compress, backend):
                sink.write_block(fh, block)
                done = block.start + len(block)
                checkpoint(fh, rows_done=done)
                bar.advance(len(block))
                if on_block is not None:
                    on_block(done)
        sink.close(fh)
    return out


def _blocks(config: CollectConfig, plan: list[tuple[int, int, int]], compress: bool,
            backend: Backend | None = None):
    """Blocks in order, made by ``backend``'s workers (:func:`retinakit.backends.ordered_map`:
    in-process for one local worker, else a process pool or Ray actors, a bounded window)."""
    if not plan:
        return
    import functools

    yield from ordered_map(
        _episode_task, [(*item, compress) for item in plan], backend=backend,
        setup=_worker_setup, setup_args=(config,), teardown=_worker_teardown,
        describe=functools.partial(_describe_block, config), workers=config.workers)
