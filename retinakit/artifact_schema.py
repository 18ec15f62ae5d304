"""What each artifact kind holds: its datasets and root attributes, as data.

The writers (``retinakit/data/``, ``retina/retina.py``, ``vision/store.py``, ``vision/train.py``,
``agent/artifact.py``, ``vision/evaluate.py``, ``agent/evaluate.py``, ``agent/tracking.py``)
make the files; this module says what they make, for people (the docs site's artifact pages are
generated from it: ``docs/hooks/artifact_pages.py``) and for ``tests/test_artifact_schema.py``,
which writes a real file of every kind and checks it against this schema both ways: every
dataset and attribute of the file is listed here, and every entry that is always there is in
the file. A writer that adds a dataset adds its :class:`Entry` here, or that test fails.

Paths are relative to the file's root. In a path, ``<S>`` is a seed, ``<name>`` a tensor's name
in a state dict, ``*`` anything below (a copy of another artifact's layout, named in the entry).
"""

from __future__ import annotations

import fnmatch
import re
from dataclasses import dataclass

from retinakit.artifacts import SCHEMA_VERSIONS


@dataclass(frozen=True)
class Entry:
    """One dataset (or a group of them) or one root attribute of an artifact kind."""

    path: str
    """Its path (datasets) or name (attributes); ``<...>`` and ``*`` as the module says."""
    what: str
    """What it holds, in a sentence."""
    dtype: str = ""
    """Its element type, e.g. ``uint8``, ``float32``, ``JSON`` (a string attribute)."""
    shape: str = ""
    """Its shape in the kind's letters, e.g. ``(N, H, W, 3)``."""
    when: str = ""
    """Empty when every file of the kind has it; else when it is there."""

    @property
    def always(self) -> bool:
        return not self.when

    def matches(self, path: str) -> bool:
        """Whether the file's dataset or attribute ``path`` is this entry."""
        pattern = re.sub(r"<[^>]+>", "*", self.path)
        return fnmatch.fnmatchcase(path, pattern)


@dataclass(frozen=True)
class KindSchema:
    """An artifact kind: what it is, what writes it, its datasets and root attributes."""

    kind: str
    summary: str
    written_by: str
    letters: str
    datasets: tuple[Entry, ...]
    attributes: tuple[Entry, ...]
    parents: str


#: Root attributes of every artifact (``artifacts.ArtifactWriter``), whatever its kind.
COMMON_ATTRIBUTES: tuple[Entry, ...] = (
    Entry("format", 'always "retinakit"', "str"),
    Entry("kind", "the artifact kind (the name of this page)", "str"),
    Entry("schema_version", "the kind's layout version; readers refuse newer ones", "int"),
    Entry("id", "a random hex id, recorded by every artifact made from this one", "str"),
    Entry("created_utc", "when the file was finished (ISO 8601)", "str"),
    Entry("config", "the stage's config dataclass, every field", "JSON"),
    Entry("software", "versions of retinakit, Python, torch, PyBullet, numpy, h5py and the "
          "git commit", "JSON"),
    Entry("parents", "the artifacts it was made from: kind, id, path, sha256 each", "JSON"),
    Entry("seed", "the stage's seed (None where it has none)", "int"),
    Entry("complete", "True once the stage finished (a partial file has False)", "bool"),
    Entry("checksums", "the integrity scheme of the datasets (fletcher32 filters on row "
          "datasets, a sha256 attribute on the others; `retinakit verify` checks them)", "int",
          when="files written since checksums"),
    Entry("resumed_software", "the software of each run that resumed the file, where it "
          "differed", "JSON", when="a run resumed under other code"),
    Entry("extended_from", "the id of the finished file a longer run went on from (a "
          "training to more epochs)", "str", when="runs extended with --resume"),
)

_LABELS: tuple[Entry, ...] = (
    Entry("labels/target_uv", "the object's position in the image by the simulator (the "
          "oracle), normalised to [-1, 1]", "float32", "(N, 2)"),
    Entry("labels/ee_xy", "the end effector's (x, y) on the table, metres", "float32", "(N, 2)"),
    Entry("labels/object_xyz", "the object's centre, metres", "float32", "(N, 3)"),
    Entry("labels/episode", "the episode of each row", "int32", "(N,)"),
    Entry("labels/step", "the step of each row within its episode", "int32", "(N,)"),
    Entry("labels/action", "the action taken from this state", "float32", "(N, 2)",
          when="schema 2"),
    Entry("labels/reward", "the centring reward of this state", "float32", "(N,)",
          when="schema 2"),
    Entry("labels/guided", "1 where the episode followed `collect --policy`", "uint8", "(N,)",
          when="files collected since --policy"),
    Entry("labels/object", 'what the object was ("cube", "random_urdfs/017/017.urdf", '
          '"box 0.050x0.031x0.080")', "bytes", "(N,)", when="files collected since round 2"),
    Entry("labels/source", "the index of each row's input in the config's `inputs`", "uint8",
          "(N,)", when="made by `retinakit merge`"),
    Entry("camera/view_matrix", "the camera's view matrix at each row (OpenGL, column-major)",
          "float32", "(N, 4, 4)"),
    Entry("camera/projection_matrix", "the camera's projection matrix", "float64", "(4, 4)"),
)
_CAMERA_GROUP = Entry("camera", "group attributes: camera_height, convention, far, fov_deg, near, "
                      "table_top: the intrinsics and the table, to reproduce the labels")

_RETINA_DATASETS: tuple[Entry, ...] = (
    Entry("nodes", "the node table: x, y (px from the fixation), dist_5, sigma, kernel width "
          "(attribute `columns`)", "float64", "(M, 5)"),
    Entry("sampling/data", "the receptive fields' weights (CSR, one row per node)", "float32",
          "(nnz,)", when="retinas not built from a shipped tessellation, or built again"),
    Entry("sampling/indices", "the pixel index of each weight (CSR)", "int32", "(nnz,)",
          when="as sampling/data"),
    Entry("sampling/indptr", "where each node's weights start (CSR)", "int32", "(M + 1,)",
          when="as sampling/data"),
    Entry("cortical/nodes", "the cortical image's node positions and splat sizes", "float64",
          "(M, 5)"),
    Entry("cortical/hemifield", "the hemifield of each node (0 left, 1 right)", "int8", "(M,)"),
    Entry("probe", "the cortical response to a probe image, to check a rebuilt retina "
          "(`recipe = rebuild`)", "float32", "(Hc, Wc)", when="a retina carried as its recipe"),
)
_RETINA_ATTRIBUTES: tuple[Entry, ...] = (
    Entry("nodes", "number of nodes M", "int"),
    Entry("nnz", "number of receptive-field weights", "int"),
    Entry("image_width", "the camera image width it samples, px", "int"),
    Entry("image_height", "the camera image height it samples, px", "int"),
    Entry("fixation_x", "the fixation column, px", "float"),
    Entry("fixation_y", "the fixation row, px", "float"),
    Entry("fixation_rule", 'which convention placed it: the geometric centre ((W - 1) / 2, '
          '(H - 1) / 2) or RetinaVision\'s integer centre (W // 2, H // 2)', "str",
          when="retinas written since the fixation conventions"),
    Entry("lens_box", "the image box the receptive fields cover: x0, y0, x1, y1", "JSON"),
    Entry("cortical_height", "the cortical image height at `cortical_scale`", "int"),
    Entry("cortical_width", "the cortical image width at `cortical_scale`", "int"),
    Entry("cortical_scale", "the cortical image size factor stored with it", "float"),
    Entry("source", 'where the nodes came from: "shipped:50k", a file, "retinavision:8k_loc.pkl"',
          "str"),
    Entry("centres", 'where an import centres its Gaussians (`retina import --centres`): '
          '"subpixel" (each node\'s true position, as RetinaVision\'s own kernels) or "rounded" '
          "(the node table's x, y, rounded to the kernel grid)", "str",
          when="retinas imported since the option (#58)"),
)

_VISION_DATASETS: tuple[Entry, ...] = (
    Entry("weights/<name>", "the best epoch's state dict, one dataset per tensor (attribute "
          "`keys`: their order)", "float32, int64"),
    Entry("history/epoch", "one row per finished epoch", "int32", "(E,)"),
    Entry("history/train_loss", "the epoch's mean training loss (MSE of (u, v))", "float64",
          "(E,)"),
    Entry("history/val_loss", "the validation loss after the epoch", "float64", "(E,)"),
    Entry("history/lr", "the learning rate of the epoch", "float64", "(E,)"),
    Entry("history/seconds", "the epoch's wall time", "float64", "(E,)"),
    Entry("split/train_index", "the rows of the cortical artifact trained on", "int64",
          "(n_train,)"),
    Entry("split/test_index", "the rows held out (group attributes: seed, val_fraction, "
          "split_by, n_rows, data_id, data_digest)", "int64", "(n_test,)"),
    Entry("split/row_fingerprint", "each row's mean pixel, target (u, v) and episode, to check "
          "data collected again on resume", "float32", "(n_rows, 4)",
          when="trainings started since row fingerprints"),
    Entry("normalisation/mean", "the per-channel input mean, of 0-255 pixels", "float32", "(3,)"),
    Entry("normalisation/std", "the per-channel input standard deviation", "float32", "(3,)"),
    Entry("checkpoint/*", "`torch.save` bytes of model, optimiser and scheduler after the last "
          "two epochs (what `--resume` continues from)", "uint8",
          when="training files; the zoo's copies leave it out"),
    Entry("retina/*", "the retina the training data was converted with, laid out as a `retina` "
          "artifact (attributes retina_id, retina_path, retina_config, fingerprint)", "",
          when="zoo copies (`zoo add`): the model runs on camera images alone"),
)
_VISION_ATTRIBUTES: tuple[Entry, ...] = (
    Entry("architecture", 'the network, e.g. "resnet64", "resnet64_coord_spatial_offset"', "str"),
    Entry("feature_dim", "the length of its feature vector", "int"),
    Entry("n_parameters", "trainable parameters", "int"),
    Entry("transform", '"retina", "downscale" or "crop": what made its input images', "str"),
    Entry("cortical_height", "the input image height", "int"),
    Entry("cortical_width", "the input image width", "int"),
    Entry("cortical_scale", "the cortical scale of its data", "float"),
    Entry("cortical_config", "the cortical artifact's config, to rebuild its transform", "JSON"),
    Entry("image_width", "the camera image width of its data, px", "int"),
    Entry("image_height", "the camera image height of its data, px", "int"),
    Entry("epochs_done", "epochs trained", "int"),
    Entry("best_epoch", "the epoch whose weights are kept (lowest validation loss)", "int"),
    Entry("best_val_loss", "its validation loss", "float"),
    Entry("stop_reason", '"converged" (the learning rate fell below min_lr) or "epochs"', "str",
          when="finished trainings of this version"),
    Entry("n_train", "training rows", "int"),
    Entry("n_test", "held-out rows", "int"),
    Entry("device", "where it trained", "str"),
    Entry("num_threads", "torch's CPU threads", "int"),
    Entry("shuffle", "how batches were drawn", "str", when="trainings of recent retinakits"),
    Entry("batches_done", "batches done in the current epoch (a checkpoint within an epoch)",
          "int", when="training files"),
    Entry("precision", '"bf16" where it trained in bf16 mixed precision', "str",
          when="bf16 trainings"),
    Entry("parent_summaries", "what a zoo card shows of each parent, kept for when the data is "
          "gone", "JSON", when="zoo copies"),
)

_SCHEMAS: tuple[KindSchema, ...] = (
    KindSchema(
        "images", "Camera images of the hand-eye scene and their labels, one row per state.",
        "`retinakit collect` (retinakit/data/collect.py); `retinakit merge`",
        "N rows, H x W camera images",
        (Entry("images", "the camera images, RGB, one chunk per image, lossless", "uint8",
               "(N, H, W, 3)"), _CAMERA_GROUP, *_LABELS),
        (Entry("width", "camera image width, px", "int"),
         Entry("height", "camera image height, px", "int"),
         Entry("n", "rows the run writes", "int"),
         Entry("episode_length", "states per episode", "int"),
         Entry("renderer", '"egl" or "tiny": the renderer that drew the images', "str"),
         Entry("rows_done", "rows written (a partial file resumes from here)", "int")),
        "none (collect); the inputs (merge); the guiding agent with `--policy`",
    ),
    KindSchema(
        "cortical", "Images through the retina (or plainly downscaled to the same pixel budget), "
        "with the labels of the images they came from.",
        "`retinakit convert` (retinakit/data/convert.py), `retinakit collect --retina`; "
        "`retinakit merge`",
        "N rows, Hc x Wc cortical images",
        (Entry("cortical", "the cortical (or downscaled) images, RGB", "uint8", "(N, Hc, Wc, 3)"),
         _CAMERA_GROUP, *_LABELS),
        (Entry("transform", '"retina", "downscale" or "crop" (the frame\'s centre window)',
               "str"),
         Entry("cortical_height", "Hc", "int"),
         Entry("cortical_width", "Wc", "int"),
         Entry("cortical_scale", "the cortical size factor", "float"),
         Entry("image_width", "the source camera image width, px", "int"),
         Entry("image_height", "the source camera image height, px", "int"),
         Entry("renderer", "the renderer of the source images", "str"),
         Entry("retina_path", 'which of the retina\'s kernels made the rows: "native" or '
               '"torch"', "str", when='transform "retina"'),
         Entry("rows_done", "rows written (a partial file resumes from here)", "int")),
        "the images artifact and, for \"retina\", the retina",
    ),
    KindSchema(
        "retina", "A software retina: its nodes, receptive fields and cortical mapping, for one "
        "camera image size and fixation.",
        "`retinakit retina build`, `retinakit retina import` (retinakit/retina/retina.py, "
        "`Retina.save`)",
        "M nodes, nnz receptive-field weights",
        _RETINA_DATASETS, _RETINA_ATTRIBUTES, "none",
    ),
    KindSchema(
        "vision_model", "A trained ResNet locator: its best weights, training history, data "
        "split and input normalisation.",
        "`retinakit train-vision` (retinakit/vision/train.py, retinakit/vision/store.py); "
        "`retinakit zoo add` copies",
        "E epochs",
        _VISION_DATASETS, _VISION_ATTRIBUTES,
        "the cortical artifact, then its own parents (the images and, for \"retina\", the retina)",
    ),
    KindSchema(
        "agent", "Trained agents (DDPG, TD3 or SAC), one per seed, with their state statistics "
        "and learning curves.",
        "`retinakit train-agent` (retinakit/agent/train.py, retinakit/agent/artifact.py); "
        "`retinakit zoo add` writes inference-only copies",
        "S seeds, E evaluations during training, d the state's length",
        (Entry("agents/seed_<S>/model", "the SB3 model zip: actor, critic, their targets and "
               "optimisers", "uint8", "(bytes,)", when="full files (not inference-only)"),
         Entry("agents/seed_<S>/actor/weights/<name>", "the actor's state dict alone",
               "float32", when="inference-only files (the zoo's)"),
         Entry("agents/seed_<S>/actor/spaces/*", "the observation and action spaces' low and "
               "high bounds (group attributes: net_arch, layer_norm, features_dim)", "float32",
               when="inference-only files"),
         Entry("agents/seed_<S>/normaliser/mean", "running mean of the state", "float64", "(d,)"),
         Entry("agents/seed_<S>/normaliser/var", "running variance of the state", "float64",
               "(d,)"),
         Entry("agents/seed_<S>/normaliser/mask", "the standardised dimensions (group "
               "attributes: count, clip, epsilon; the seed's group: steps, wall_s, "
               "final_eval_reward)", "bool", "(d,)"),
         Entry("agents/seed_<S>/best/*", "the same model and normaliser for the seed's agent at "
               "its best curve point (attributes step, eval_reward)", "",
               when="full files of recent retinakits"),
         Entry("curve/steps", "steps at which the agent was evaluated", "int64", "(E,)"),
         Entry("curve/rewards", "mean noiseless episode reward per seed and evaluation",
               "float32", "(S, E)"),
         Entry("curve/mean", "over seeds", "float32", "(E,)"),
         Entry("curve/std", "over seeds", "float32", "(E,)"),
         Entry("diagnostics/seed_<S>/steps", "the training's diagnostics, one row per logging "
               "interval (about every 1000 steps and at each curve point): its step",
               "int64", "(N,)", when="files of recent retinakits"),
         Entry("diagnostics/seed_<S>/<name>", "one column of them (retinakit/agent/"
               "diagnostics.py COLUMNS: q_mean, q_max, critic_loss, actor_loss, "
               "action_abs_mean, action_clamp_fraction, *_grad_norm(_max), obs_mean_abs, "
               "obs_std, obs_clip_fraction, features_mean, features_std; NaN: not measured; "
               "`retinakit inspect AGENT --diagnostics PNG` draws them)", "float32", "(N,)",
               when="files of recent retinakits"),
         Entry("checkpoint/*", "what `--resume` continues from", "", when="interrupted runs"),
         Entry("vision_model/*", "the vision_model the features come from, whole (its root "
               "attributes on the group)", "", when="features states")),
        (Entry("state", '"dynamics" ([u, v, x, y]), "features" or "features+uv"', "str"),
         Entry("locator", 'where (u, v) came from in training: "oracle" or "threshold"', "str"),
         Entry("obs_dim", "d", "int"),
         Entry("action_dim", "2: (dx, dy)", "int"),
         Entry("feature_dim", "the vision features' length (0: none)", "int"),
         Entry("seeds", "the seeds trained", "JSON"),
         Entry("primary_seed", "the seed `load` and `evaluate` use by default", "int"),
         Entry("image_width", "the camera image width it trained with, px", "int"),
         Entry("image_height", "the camera image height it trained with, px", "int"),
         Entry("episode_steps", "steps per training episode", "int"),
         Entry("algorithm", '"ddpg", "td3" or "sac" (absent in older files: ddpg)', "str",
               when="files of recent retinakits"),
         Entry("training_state", "False in an inference-only file", "bool",
               when="inference-only files"),
         Entry("snapshot", '"best": each seed\'s agent is its best snapshot (its group\'s '
               "attributes step, snapshot_step, eval_reward; `zoo add --snapshot best`)", "str",
               when="best-snapshot copies"),
         Entry("parent_summaries", "what a zoo card shows of each parent", "JSON",
               when="zoo copies")),
        "the vision model, for features states; none otherwise",
    ),
    KindSchema(
        "evaluation", "The result of `retinakit evaluate` or `retinakit track`: its metrics "
        "(the JSON attribute `metrics`) and the per-item data behind them. Attribute `subject` "
        'says which: "vision_model", "agent" or "tracking".',
        "`retinakit evaluate` (retinakit/vision/evaluate.py, retinakit/agent/evaluate.py), "
        "`retinakit track` (retinakit/agent/tracking.py)",
        "N test images or episodes, T steps, E tracking episodes, S timed stages",
        (Entry("predictions", "the model's (u, v) per test image", "float32", "(N, 2)",
               when='subject "vision_model"'),
         Entry("targets", "the true (u, v)", "float32", "(N, 2)", when='subject "vision_model"'),
         Entry("index", "the rows of the data file tested", "int64", "(N,)",
               when='subject "vision_model"'),
         Entry("eccentricity/*", "edges, count, mean_error_uv, mean_error_px per bin of the "
               "target's |(u, v)|", "", when='subject "vision_model"'),
         Entry("objects", "each test row's labels/object (what the target was)", "bytes",
               "(N,)", when='subject "vision_model", data with labels/object'),
         Entry("history/*", "the model's training history (epoch, lr, train_loss, val_loss, "
               "seconds)", "float64", when='subject "vision_model"'),
         Entry("episode_rewards", "one reward per episode", "float32", "(N,)",
               when='subject "agent"'),
         Entry("success", "centred after the last step", "bool", "(N,)", when='subject "agent"'),
         Entry("moves_needed", "the first centred step (1-based), 0 = never", "int32", "(N,)",
               when='subject "agent"'),
         Entry("final_uv", "oracle (u, v) after the last step", "float32", "(N, 2)",
               when='subject "agent"'),
         Entry("final_error_px", "|final (u, v)| in camera pixels", "float32", "(N,)",
               when='subject "agent"'),
         Entry("final_ee_xy", "the end effector after the last step", "float32", "(N, 2)",
               when='subject "agent"'),
         Entry("step_rewards", "the reward of each step", "float32", "(N, T)",
               when='subject "agent"'),
         Entry("step_uv", "oracle (u, v) at the reset and after each step", "float32",
               "(N, T + 1, 2)", when='subject "agent"'),
         Entry("seen_uv", "the (u, v) the agent was given (agent), or the locator gave after "
               "each step (tracking)", "float32", "(N, T + 1, 2) / (E, T, 2)",
               when='subject "agent" or "tracking"'),
         Entry("group", "each episode's entry of the `--object` list", "int32", "(N,)",
               when='subject "agent"'),
         Entry("objects", "each episode's object", "bytes", "(N,)", when='subject "agent"'),
         Entry("objects_xyz", "the objects' centres", "float32", "(N, K, 3)",
               when='subject "agent"'),
         Entry("tables", "each episode's table top", "bytes", "(N,)", when='subject "agent"'),
         Entry("episodes_done", "episodes finished (a partial file resumes from here)", "",
               when="partial agent evaluations"),
         Entry("time", "seconds since the episode's reset at each new state", "float64",
               "(E, T)", when='subject "tracking"'),
         Entry("object_uv", "oracle (u, v) of the target after each step", "float32",
               "(E, T, 2)", when='subject "tracking"'),
         Entry("action", "the action of each step", "float32", "(E, T, 2)",
               when='subject "tracking"'),
         Entry("error_px", "|oracle (u, v)| in camera pixels", "float32", "(E, T)",
               when='subject "tracking"'),
         Entry("error_m", "view centre to target centre, metres", "float32", "(E, T)",
               when='subject "tracking"'),
         Entry("object_xyz", "the target's centre after each step", "float32", "(E, T, 3)",
               when='subject "tracking"'),
         Entry("ee_xy", "the end effector after each step", "float32", "(E, T, 2)",
               when='subject "tracking"'),
         Entry("stage_ms", "each stage's latency, ms (attribute `stages` names them)",
               "float32", "(E, T, S)", when='subject "tracking"'),
         Entry("start_uv", "oracle (u, v) at the reset", "float32", "(E, 2)",
               when='subject "tracking"')),
        (Entry("subject", '"vision_model", "agent" or "tracking"', "str"),
         Entry("metrics", "every metric the command printed", "JSON"),
         Entry("<metric>", "one attribute per scalar metric (mse, mae, mean_error_px, ...)",
               "float", when='subject "vision_model"'),
         Entry("<model attribute>", "the evaluated model's architecture, transform, sizes and "
               "training facts, copied", "", when='subject "vision_model"'),
         Entry("locator", "the locator the agent ran on", "str", when='subject "agent" or '
               '"tracking"'),
         Entry("state", "the agent's state", "str", when='subject "agent"'),
         Entry("object", "the `--object` spec", "str", when='subject "agent"'),
         Entry("groups", "the entries of the `--object` list", "JSON", when='subject "agent"'),
         Entry("motion", "the target's motion", "str", when='subject "tracking"'),
         Entry("stages", "the timed stages' names", "JSON", when='subject "tracking"')),
        "the evaluated model (and the data, for a vision model; the vision model, for an agent "
        "on `--locator vision`)",
    ),
)

#: Every artifact kind's schema, by kind.
SCHEMAS: dict[str, KindSchema] = {s.kind: s for s in _SCHEMAS}


def schema_of(kind: str) -> KindSchema:
    """The schema of ``kind`` (KeyError for a kind artifacts.SCHEMA_VERSIONS does not know)."""
    if kind not in SCHEMA_VERSIONS:
        raise KeyError(kind)
    return SCHEMAS[kind]
