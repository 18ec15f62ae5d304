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

from retinakit.errors import ConfigError
from retinakit_cli.app import handle_errors, out_console
from retinakit_cli.backend_options import (
    backend_option,
    make_backend,
    ray_address_option,
    task_cpus_option,
    task_gpus_option,
)
from retinakit_cli.output_options import force_option, on_existing, restart_option, resume_option
from retinakit_cli.scene_options import (
    OBJECT_HELP,
    colour_option,
    fixations_option,
    label_centre_option,
    object_scale_option,
    parse_colour_option,
    parse_factors,
    saccade_option,
    stereo_option,
    table_option,
    task_option,
)
from retinakit_cli.stage_options import (
    LOCATOR_PANEL,
    RUNTIME_PANEL,
    SCENE_PANEL,
    config_option,
    field_option,
    file_mapping,
    like_layer,
    like_option,
    print_config_option,
    print_stage,
    register_stage,
    resolve_config,
)


def _evaluate_vision_model(model: Path, options: dict[str, Any]) -> None:
    from retinakit.vision.evaluate import EvaluateVisionConfig, evaluate_vision

    flags = dict(
        model=str(model), data="" if options.get("data") is None else str(options["data"]),
        out=None if options.get("out") is None else str(options["out"]),
        figures=None if options.get("figures") is None else str(options["figures"]),
        batch_size=options["batch_size"], limit=options["limit"], device=options["device"],
        num_threads=options["num_threads"], precision=options["precision"] or "",
    )
    cfg = options["resolve"](EvaluateVisionConfig, "evaluate-vision", flags)
    if cfg is None:
        return  # --print-config
    if not cfg.data:
        raise ConfigError("--data: a cortical artifact is required to evaluate a vision model")
    result = evaluate_vision(cfg, backend=options["backend"], on_existing=options["on_existing"])
    m = result.metrics
    table = Table(
        title=f"{model} on {cfg.data} ({m['subset']}, {m['n']} images)",
        show_header=False,
        title_justify="left",
    )
    table.add_column(style="bold")
    table.add_column(justify="right")
    for key in (
        "mse",
        "mae_u",
        "mae_v",
        "mae",
        "mean_error_uv",
        "mae_px_u",
        "mae_px_v",
        "mean_error_px",
        "median_error_px",
    ):
        table.add_row(key, f"{m[key]:.2f}" if "px" in key else f"{m[key]:.5f}")
    out_console.print(table)
    ecc = Table(title="error by eccentricity |(u, v)| of the target", title_justify="left")
    for col in ("bin", "count", "mean error (u, v)", "mean error (px)"):
        ecc.add_column(col, justify="right")
    t = result.eccentricity
    for i, count in enumerate(t["count"]):
        uv, px = t["mean_error_uv"][i], t["mean_error_px"][i]
        ecc.add_row(
            f"{t['edges'][i]:.2f}-{t['edges'][i + 1]:.2f}",
            str(count),
            "-" if math.isnan(uv) else f"{uv:.4f}",
            "-" if math.isnan(px) else f"{px:.2f}",
        )
    out_console.print(ecc)
    if m.get("by_source"):
        src = Table(title="by input of the merged dataset", title_justify="left")
        for col in ("input", "images", "mse", "mae", "mean error (px)"):
            src.add_column(col, justify="right")
        for row in m["by_source"]:
            src.add_row(row["input"], str(row["n"]), f"{row['mse']:.5f}", f"{row['mae']:.5f}",
                        f"{row['mean_error_px']:.2f}")
        out_console.print(src)
    if result.out:
        out_console.print(f"wrote {result.out}")
    for fig in result.figures:
        out_console.print(f"wrote {fig}")


def _evaluate_agent(agent: Path, options: dict[str, Any]) -> None:
    from retinakit.agent.evaluate import EvaluateAgentConfig, evaluate_agent

    if options.get("data") is not None:
        raise ConfigError(
            "--data: only used for vision models (an agent is evaluated in the environment)"
        )
    if options["object_set"] is not None:
        from retinakit.sim.objects import SETS

        if options["object_set"] not in SETS:
            raise ConfigError(f"--object-set: expected one of {', '.join(SETS)}, "
                              f"found {options['object_set']!r}")
    objects = [o for o in (options["object"], options["object_set"]) if o]
    if not objects:  # the object it was trained on: the cube, or a features agent's own
        from retinakit.artifacts import read_info

        objects = [str(read_info(agent).config.get("object") or "cube")]
    flags = dict(
        agent=str(agent), locator=options["locator"],
        vision=None if options.get("vision") is None else str(options["vision"]),
        episodes=options["episodes"], steps=options["steps"],
        object=",".join(objects), second_object=options["second_object"],
        object_scale=options["object_scale"], label_centre=options["label_centre"],
        task=options["task"],
        colour=parse_colour_option(options["colour"]),
        table=options["table"], randomise=parse_factors(options["randomise"]),
        seed=options["seed"], agent_seed=options["agent_seed"], snapshot=options["snapshot"],
        width=options["width"], height=options["height"],
        video=None if options.get("video") is None else str(options["video"]),
        video_episodes=options.get("video_episodes", 1), precision=options["precision"] or "",
        fixations=options["fixations"], saccade=options["saccade"], stereo=options["stereo"],
    )
    taken = options["like"]
    if taken.get("locator") == "vision" and options["locator"] not in (None, "vision"):
        taken = {k: v for k, v in taken.items() if k not in ("locator", "vision")}
    if options["object"] is None and options["object_set"] is None:
        taken = {"object": flags["object"], **taken}  # below --like, --config and the flags
    cfg = options["resolve"](EvaluateAgentConfig, "evaluate-agent", flags, taken,
                             {"object": "object_set" if options["object"] is None
                              else "object_"})
    if cfg is None:
        return  # --print-config
    # with --out the file is written as the episodes finish (resumable), else only measured
    result = evaluate_agent(cfg, backend=options["backend"], out=options.get("out"),
                            on_existing=options["on_existing"])
    m = result.metrics
    what = m["locator"] or "features"
    if m.get("fixations", 1) > 1:
        what += f" x{m['fixations']} fixations"
    if m.get("stereo", 0.0) > 0:
        what += f", stereo {m['stereo']:g}"
    if m.get("snapshot") == "best":
        what += f", seed {m['agent_seed']}'s best snapshot, step {m['snapshot_step']:,}"
    table = Table(title=f"{agent} ({m['state']} agent, {what}, {m['object']}): {m['episodes']} "
                  f"episodes x {m['steps']} steps", show_header=False, title_justify="left")
    table.add_column(style="bold")
    table.add_column(justify="right")
    table.add_row("episode reward (Table V)", f"{m['mean_reward']:.3f} ± {m['std_reward']:.3f}")
    table.add_row("success rate (centred at the end)", f"{m['success_rate']:.1%}")
    table.add_row("moves needed (successful episodes)", f"{m['mean_moves_needed']:.2f}")
    table.add_row("final error (px, mean / median)",
                  f"{m['final_error_px_mean']:.1f} / {m['final_error_px_median']:.1f}")
    table.add_row("reward by step", " ".join(f"{r:.3f}" for r in m["mean_reward_by_step"]))
    if "locator_error_uv_start" in m and m["locator"] != "oracle":
        table.add_row("locator error |u|+|v| (start / after moves)",
                      f"{m['locator_error_uv_start']:.3f} / "
                      f"{m['locator_error_uv_after_moves']:.3f}")
    out_console.print(table)
    if m.get("by_group"):
        groups = Table(title="by object (each the same episode seeds)", title_justify="left")
        for col in ("object", "episodes", "reward (Table V)", "centred", "moves", "final px"):
            groups.add_column(col, justify="right")
        for row in [*m["by_group"], {**m, "object": "all"}]:
            groups.add_row(row["object"], str(row["episodes"]),
                           f"{row['mean_reward']:.3f} ± {row['std_reward']:.3f}",
                           f"{row['success_rate']:.0%}", f"{row['mean_moves_needed']:.2f}",
                           f"{row['final_error_px_mean']:.1f}")
        out_console.print(groups)
    if len(m.get("by_family", [])) > 1:
        families = Table(title="by shape family (worst: "
                         f"{m['worst_family']['family']}, {m['worst_family']['success_rate']:.0%}"
                         f" centred; mean over families {m['family_mean']['success_rate']:.0%})",
                         title_justify="left")
        for col in ("family", "episodes", "reward (Table V)", "centred"):
            families.add_column(col, justify="right")
        for row in m["by_family"]:
            families.add_row(row["family"], str(row["episodes"]),
                             f"{row['mean_reward']:.3f} ± {row['std_reward']:.3f}",
                             f"{row['success_rate']:.0%}")
        out_console.print(families)
    if options.get("by_object"):
        objects = Table(title="by target object", title_justify="left")
        for col in ("object", "episodes", "reward (Table V)", "centred"):
            objects.add_column(col, justify="right")
        for row in m["by_object"]:
            objects.add_row(row["object"], str(row["episodes"]),
                            f"{row['mean_reward']:.3f} ± {row['std_reward']:.3f}",
                            f"{row['success_rate']:.0%}")
        out_console.print(objects)
    if m.get("two_objects"):
        two = m["two_objects"]
        out_console.print(
            f"two objects ({two['objects_apart_cm_mean']:.1f} cm apart on average): the final "
            f"view centre is {two['distance_to_target_cm_mean']:.1f} cm from the target, "
            f"{two['distance_to_second_cm_mean']:.1f} cm from the second object, "
            f"{two['distance_to_midpoint_cm_mean']:.1f} cm from their midpoint; nearest to the "
            f"target {two['nearest_target']:.0%}, the second {two['nearest_second']:.0%}, the "
            f"midpoint {two['nearest_midpoint']:.0%} of the episodes")
    if options.get("out") is not None:
        out_console.print(f"wrote {options['out']}")
    if result.video is not None:
        out_console.print(f"wrote {result.video}")
    if options.get("baselines"):
        _print_baselines(cfg, result, options["backend"])


def _print_baselines(cfg: Any, result: Any, backend: Any) -> None:
    """The baselines of ``retinakit.agent.evaluate.baseline_configs`` run on the same episodes,
    one table with the evaluation's own row first."""
    from retinakit.agent.evaluate import baseline_configs, evaluate_agent

    m = result.metrics
    size = (m["image_width"], m["image_height"])
    rows = [("this evaluation", m)]
    for name, baseline in baseline_configs(cfg, size).items():
        rows.append((name, evaluate_agent(baseline, backend=backend).metrics))
    table = Table(title=f"baselines on the same {m['episodes']} episodes", title_justify="left")
    for col in ("run", "(u, v) from", "reward (Table V)", "centred", "final px"):
        table.add_column(col, justify="right")
    for name, row in rows:
        what = row["locator"] or "features"
        if row.get("fixations", 1) > 1:
            what += f" x{row['fixations']}"
        table.add_row(name, what,
                      f"{row['mean_reward']:.3f} ± {row['std_reward']:.3f}",
                      f"{row['success_rate']:.0%}", f"{row['final_error_px_mean']:.1f}")
    out_console.print(table)
    meaning = {"oracle": "the agent given the label's (u, v), the ceiling a locator can reach",
               "zoo locator": "the zoo's ddpg_dynamics on resnet64_retina_anyobject (25 "
                              "fixations), what one gets without training"}
    out_console.print("; ".join(f"{name}: {meaning[name]}" for name, _ in rows[1:]))


#: Artifact kind -> evaluator(artifact path, options of the command).
EVALUATORS: dict[str, Callable[[Path, dict[str, Any]], None]] = {
    "vision_model": _evaluate_vision_model,
    "agent": _evaluate_agent,
}


_V = "retinakit.vision.evaluate:EvaluateVisionConfig"
_A = "retinakit.agent.evaluate:EvaluateAgentConfig"
VISION_PANEL = "Vision models"
EPISODES_PANEL = "Agents: episodes and video"


@handle_errors
def evaluate(
    ctx: typer.Context,
    artifact: Path = typer.Argument(None, help="A trained artifact: vision_model or agent.",
                                    show_default=False),
    data: Path = typer.Option(
        None, "--data", help="vision_model: the cortical artifact to test on."
    ),
    out: Path = field_option(_V, "out", "--out", "-o",
                             help="Write an evaluation artifact here."),
    episodes: int = field_option(_A, "episodes", "--episodes",
                                 help="agent: episodes (the paper: 100)."),
    locator: str = field_option(_A, "locator", "--locator", show_default=False,
                                help="agent: oracle, threshold or vision (default: as trained)."),
    vision: Path = field_option(_A, "vision", "--vision", show_default=False,
                                help="agent: the vision_model for --locator vision."),
    like: Path = like_option("camera size, scene and vision locator"),
    config: Path = config_option(),
    print_config: bool = print_config_option(),
    object_: str = typer.Option(
        None, "--object", rich_help_panel=SCENE_PANEL, show_default=False,
        help=f"agent: {OBJECT_HELP} A comma list is evaluated entry by entry (the same seeds "
        "each), with a table per entry and all together. Default: the agent's training object "
        "(the cube for the paper's agents)."),
    object_set: str = typer.Option(None, "--object-set", rich_help_panel=SCENE_PANEL,
                                   help="agent: a set (e.g. random-test, mesh-objects), added to "
                                        "--object's entries."),
    object_scale: float = object_scale_option(_A),
    label_centre: str = label_centre_option(_A),
    task: str = task_option(_A),
    colour: str = colour_option(),
    table_: str = table_option(_A),
    randomise: str = typer.Option(None, "--randomise", rich_help_panel=SCENE_PANEL,
                                  help="agent: factors drawn per episode (colours, table, light, "
                                       "camera; see collect --help)."),
    second_object: str = field_option(
        _A, "second_object", "--second-object", rich_help_panel=SCENE_PANEL,
        help="agent: a second object in view (any --object spec); reports where the final view "
        "centre is: at the target, the second object or between."),
    width: int = field_option(_A, "width", "--width", rich_help_panel=SCENE_PANEL,
                              show_default=False, help="agent: camera width (default: the "
                              "vision locator's, else as trained)."),
    height: int = field_option(_A, "height", "--height", rich_help_panel=SCENE_PANEL,
                               show_default=False, help="agent: camera height (likewise)."),
    fixations: int = fixations_option(_A),
    saccade: float = saccade_option(_A),
    stereo: float = stereo_option(_A),
    precision: str = field_option(
        _V, "precision", "--precision", rich_help_panel=LOCATOR_PANEL, show_default=False,
        help="the vision model's numerics, fp32 or bf16 (default: those it was trained in; a "
        "bf16-trained ResNet is off by ~0.01 more in fp32)."),
    steps: int = field_option(_A, "steps", "--steps", rich_help_panel=EPISODES_PANEL,
                              help="agent: steps per episode (the paper: 5)."),
    seed: int = field_option(_A, "seed", "--seed", rich_help_panel=EPISODES_PANEL,
                             help="agent: episode i uses seed + i."),
    agent_seed: int = field_option(_A, "agent_seed", "--agent-seed",
                                   rich_help_panel=EPISODES_PANEL, show_default=False,
                                   help="agent: which trained seed (default: the first)."),
    snapshot: str = field_option(_A, "snapshot", "--snapshot", rich_help_panel=EPISODES_PANEL,
                                 help="agent: that seed's agent at the end of training (final, "
                                      "what Table V reports) or at its best curve point (best)."),
    baselines: bool = typer.Option(
        False, "--baselines", rich_help_panel=EPISODES_PANEL,
        help="agent: also run the same episodes with the oracle's (u, v) (the ceiling) and with "
        "the zoo's dynamics agent on its any-object locator (no training), and print the three "
        "side by side."),
    by_object_: bool = typer.Option(False, "--by-object", rich_help_panel=EPISODES_PANEL,
                                    help="agent: also a table of every target object (the "
                                         "members of a set), as the artifact records them."),
    video: Path = field_option(_A, "video", "--video", rich_help_panel=EPISODES_PANEL,
                               help="agent: a browser-playable video (.mp4, H.264) or image "
                                    "strip (.png) of the first episodes: the camera view (the "
                                    "cross is the fixation, the red dot the target, the yellow "
                                    "ring where the locator saw it) beside the cortical and "
                                    "back-projected images, with each step's reward."),
    video_episodes: int = field_option(_A, "video_episodes", "--video-episodes",
                                       rich_help_panel=EPISODES_PANEL,
                                       help="agent: episodes the --video shows."),
    figures: Path = field_option(_V, "figures", "--figures", rich_help_panel=VISION_PANEL,
                                 help="Write PNG figures into this folder."),
    batch_size: int = field_option(_V, "batch_size", "--batch-size",
                                   rich_help_panel=VISION_PANEL,
                                   help="Images per forward pass."),
    limit: int = field_option(_V, "limit", "--limit", rich_help_panel=VISION_PANEL,
                              help="Evaluate the first N test items only (0: all)."),
    resume: bool = resume_option(
        "agent, with --out: finish an interrupted evaluation (OUT.partial) from the episodes it "
        "had; a finished OUT with the same options is kept as it is (a vision model's "
        "evaluation is one pass: rerun it)."),
    restart: bool = restart_option(),
    force: bool = force_option(),
    device: str = field_option(_V, "device", "--device", rich_help_panel=RUNTIME_PANEL,
                               help="auto (CUDA when available), cpu or cuda."),
    num_threads: int = field_option(
        _V, "num_threads", "--num-threads", rich_help_panel=RUNTIME_PANEL,
        help="CPU threads for torch (0: every core, or OMP_NUM_THREADS where set; 1 beside "
        "another job on a small machine)."),
    backend: str = backend_option(),
    ray_address: str = ray_address_option(),
    workers: int = typer.Option(None, "--workers", "-w", rich_help_panel=RUNTIME_PANEL,
                                help="With --backend ray: workers (default: one per free CPU, "
                                     "or GPU with --task-gpus).", show_default=False),
    task_cpus: float = task_cpus_option(),
    task_gpus: float = task_gpus_option(),
) -> None:
    """Evaluate a trained artifact; what is measured depends on its kind.

    Example: `retinakit evaluate model_cards/ddpg_dynamics/ddpg_dynamics.h5 --episodes 20`
    \f
    vision_model: test-split MSE, mean absolute (u, v) error, error in camera pixels, error by
    eccentricity, loss-curve and error-scatter figures (the split recorded in the model is used
    when --data is its training dataset; the whole file otherwise).

    agent: the paper's Table V protocol, mean ± std episode reward over --episodes noiseless
    episodes of --steps steps, plus the success rate (centred within 0.05 at the end), the moves
    needed and the final pixel error; --locator vision runs a dynamics agent on a ResNet's (u, v).

    --config FILE.yaml takes an evaluate-vision or evaluate-agent stage block (or the fields of
    its config: model or agent, data, episodes, ...); --like MODEL takes a vision model's camera
    size and makes it the locator (--locator vision --vision MODEL).

    --backend ray runs the episode ranges (agent) or batches (vision model) on a Ray cluster;
    the results are the same.
    """
    from retinakit.artifacts import guard_output, read_info

    if artifact is None and config is not None:  # the file names it (model: or agent:)
        file_fields = file_mapping(config)
        found = file_fields.get("agent") or file_fields.get("model")
        artifact = None if not found else Path(str(found))
    if artifact is None:
        raise ConfigError("evaluate: missing ARTIFACT (give it on the command line, or as "
                          "agent: or model: in --config)")
    kind = read_info(artifact).kind
    if kind not in EVALUATORS:
        raise ConfigError(
            f"{artifact}: cannot evaluate a '{kind}' artifact "
            f"(expected one of: {', '.join(sorted(EVALUATORS))})"
        )
    runner = make_backend(backend, ray_address, workers=workers, cpus=task_cpus, gpus=task_gpus)
    mode = on_existing(resume, restart, force)
    if kind != "agent" and (resume or restart):
        raise ConfigError(f"--{'resume' if resume else 'restart'}: only for an agent's evaluation "
                          "(a vision model's is one pass: rerun it, --force replaces OUT)")
    if baselines and kind != "agent":
        raise ConfigError("--baselines: only for an agent's evaluation (the oracle and the zoo's "
                          "locator run the same episodes)")
    if (resume or restart) and out is None:
        raise ConfigError(f"--{'resume' if resume else 'restart'}: continues or discards the "
                          "evaluation file of --out; pass --out")
    if out is not None and kind != "agent" and not print_config:
        guard_output(out, mode)  # before the evaluation: a refusal costs nothing
        # (an agent's evaluation applies it itself, resumably)
    if num_threads < 0:
        raise ConfigError(f"--num-threads: expected 0 (every core) or more, found {num_threads}")
    from retinakit.threads import set_threads

    set_threads(num_threads)

    def resolve(cls: type, stage: str, flags: dict[str, Any], taken: dict[str, Any] | None = None,
                params: dict[str, str] | None = None) -> Any:
        """The evaluator's config from the flags, --like and --config (None: printed)."""
        cfg, _ = resolve_config(ctx, cls, stage, flags, config_file=config, like=taken,
                                params={"table": "table_", "model": "artifact",
                                        "agent": "artifact", **(params or {})})
        if print_config:
            print_stage(stage, cfg)
            return None
        return cfg

    EVALUATORS[kind](
        artifact,
        {
            "resolve": resolve,
            "like": like_layer(like),
            "backend": runner,
            "num_threads": num_threads,
            "data": data,
            "out": out,
            "on_existing": mode,
            "figures": figures,
            "batch_size": batch_size,
            "limit": limit,
            "device": device,
            "precision": precision,
            # agent options
            "locator": locator,
            "vision": vision,
            "fixations": fixations,
            "saccade": saccade,
            "stereo": stereo,
            "episodes": episodes,
            "steps": steps,
            "object": object_,
            "object_set": object_set,
            "object_scale": object_scale,
            "label_centre": label_centre,
            "task": task,
            "colour": colour,
            "table": table_,
            "randomise": randomise,
            "second_object": second_object,
            "seed": seed,
            "agent_seed": agent_seed,
            "snapshot": snapshot,
            "width": width,
            "height": height,
            "video": video,
            "video_episodes": video_episodes,
            "by_object": by_object_,
            "baselines": baselines,
        },
    )


def register(app: typer.Typer) -> None:
    register_stage(app, "evaluate", evaluate)
