"""``retinakit train-agent`` (and ``retinakit bench agent``): DDPG (or TD3, SAC) on the hand-eye
task."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.table import Table

from retinakit.config import require
from retinakit_cli.app import bench_app, bench_json_option, handle_errors, out_console, save_bench
from retinakit_cli.backend_options import (
    backend_option,
    make_backend,
    ray_address_option,
    task_cpus_option,
    task_gpus_option,
)
from retinakit_cli.log_options import (
    log_dir_of,
    no_tensorboard_option,
    tensorboard_option,
    wandb_option,
)
from retinakit_cli.output_options import force_option, on_existing, restart_option, resume_option
from retinakit_cli.scene_options import object_scale_option, parse_factors, table_option
from retinakit_cli.stage_options import (
    RUNTIME_PANEL,
    SCENE_PANEL,
    TRAINING_PANEL,
    chosen,
    config_option,
    field_default,
    field_option,
    given,
    like_layer,
    like_option,
    print_config_option,
    print_stage,
    register_stage,
    resolve_config,
)

_C = "retinakit.agent.train:TrainAgentConfig"


def parse_seeds(text: str | None, seed: int) -> tuple[int, ...]:
    """``--seeds 0,1,2`` (or the single ``--seed``) as a tuple of ints."""
    if not text:
        return (seed,)
    try:
        seeds = tuple(int(s) for s in text.split(",") if s.strip())
    except ValueError:
        seeds = ()
    require(
        bool(seeds), f"--seeds: expected comma-separated integers such as 0,1,2, found {text!r}"
    )
    return seeds


@handle_errors
def train_agent_command(
    ctx: typer.Context,
    state: str = field_option(
        _C, "state", "--state",
        help="dynamics (u, v, x, y), features (ResNet features + x, y) or features+uv."),
    vision: Path = field_option(_C, "vision", "--vision", show_default=False,
                                help="features: the vision_model artifact (retina + ResNet)."),
    steps: int = field_option(_C, "steps", "--steps",
                              help="Environment steps per seed (the paper: 100k)."),
    seed: int = typer.Option(field_default(_C, "seeds")[0], "--seed", help="Seed of one run."),
    seeds: str = typer.Option(
        None, "--seeds", help="Several seeds, e.g. 0,1,2: a mean ± std curve."
    ),
    out: Path = typer.Option(Path("agent.h5"), "--out", "-o", help="The agent artifact to write."),
    like: Path = like_option("camera size (and, for features states, the vision model)"),
    config: Path = config_option(),
    print_config: bool = print_config_option(),
    object_: str = field_option(
        _C, "object", "--object", rich_help_panel=SCENE_PANEL,
        help="The training object (any evaluate --object spec: a mesh or URDF file, a set). A "
        "features agent learns from the images and centres what it was trained on: train it on "
        "your object. A dynamics agent sees only (u, v, x, y), whatever the object: reuse it "
        "with your object's locator (evaluate --locator vision)."),
    object_scale: float = object_scale_option(_C),
    randomise: str = typer.Option(
        None, "--randomise", rich_help_panel=SCENE_PANEL,
        help="Factors drawn per episode (objects, colours, table, light, camera; see collect "
        "--help), e.g. those the features' vision model was trained on."),
    table: str = table_option(_C),
    locator: str = field_option(
        _C, "locator", "--locator", rich_help_panel=TRAINING_PANEL,
        help="dynamics: where (u, v) comes from: oracle or threshold."),
    algo: str = field_option(
        _C, "algo", "--algo", rich_help_panel=TRAINING_PANEL,
        help="ddpg (the paper's), td3 or sac: SB3's TD3 / SAC on the same "
        "networks and learning rates (SAC evaluated deterministically)."),
    eval_every: int = field_option(_C, "eval_every", "--eval-every",
                                   rich_help_panel=TRAINING_PANEL,
                                   help="Evaluate every N steps."),
    eval_episodes: int = field_option(_C, "eval_episodes", "--eval-episodes",
                                      rich_help_panel=TRAINING_PANEL,
                                      help="Noiseless episodes per evaluation."),
    episode_steps: int = field_option(_C, "episode_steps", "--episode-steps",
                                      rich_help_panel=TRAINING_PANEL),
    learning_starts: int = field_option(
        _C, "learning_starts", "--learning-starts", rich_help_panel=TRAINING_PANEL,
        help="Steps of noise-driven exploration before updates."),
    buffer_size: int = field_option(_C, "buffer_size", "--buffer-size",
                                    rich_help_panel=TRAINING_PANEL),
    batch_size: int = field_option(_C, "batch_size", "--batch-size",
                                   rich_help_panel=TRAINING_PANEL),
    gradient_steps: int = field_option(
        _C, "gradient_steps", "--gradient-steps", rich_help_panel=TRAINING_PANEL,
        help="Updates per vector step (-1: one per transition stored, i.e. --envs of them, as "
        "one environment trains; 1: one per vector step, N times fewer with --envs N).",
    ),
    update: str = field_option(
        _C, "update", "--update", rich_help_panel=TRAINING_PANEL,
        help="DDPG's gradient step: fused (hand-fused, fast), compiled (fused + torch.compile), "
        "autograd, or sb3 (SB3's TD3.train). TD3 and SAC always take SB3's.",
    ),
    standardise_features: bool = field_option(
        _C, "standardise_features", "--standardise-features", rich_help_panel=TRAINING_PANEL,
        help="features states: standardise the ResNet features by their running mean/std too "
        "(the paper: only x, y; for networks whose features are not centred, e.g. ResNet128).",
    ),
    actor_lr: float = field_option(
        _C, "actor_lr", "--actor-lr", rich_help_panel=TRAINING_PANEL,
        help="The actor's Adam learning rate (the paper's 1e-4)."),
    grad_clip: float = field_option(
        _C, "grad_clip", "--grad-clip", metavar="NORM", rich_help_panel=TRAINING_PANEL,
        help="Clip the actor's and the critic's gradient each to this global L2 norm before "
        "Adam (default: none, the paper)."),
    target_policy_noise: float = field_option(
        _C, "target_policy_noise", "--target-policy-noise", metavar="SIGMA",
        rich_help_panel=TRAINING_PANEL,
        help="TD3's target policy smoothing: noise of this std (clipped at 0.5) on the target "
        "action (default: DDPG none, TD3 0.2)."),
    width: int = field_option(
        _C, "width", "--width", rich_help_panel=SCENE_PANEL, show_default=False,
        help="Camera image width (default: the --vision model's, else the environment's, "
        "1280)."),
    height: int = field_option(_C, "height", "--height", rich_help_panel=SCENE_PANEL,
                               show_default=False,
                               help="Camera image height (likewise; 800)."),
    n_envs: int = field_option(
        _C, "n_envs", "--envs", "--n-envs", rich_help_panel=RUNTIME_PANEL,
        help="Parallel training environments (rendering ones in subprocesses; features states: "
        "one retina + ResNet pass per step for all).",
    ),
    torch_threads: int = field_option(
        _C, "torch_threads", "--threads", rich_help_panel=RUNTIME_PANEL,
        help="torch threads (0: every core, or OMP_NUM_THREADS where set; 1 "
        "beside another job). The fused update gives the same agent on any count; --resume may "
        "change it."
    ),
    device: str = field_option(_C, "device", "--device", rich_help_panel=RUNTIME_PANEL,
                               help="torch device of the networks."),
    resume: bool = resume_option(
        "Continue from OUT.checkpoint (same options; --threads may differ) after an "
        "interruption; a finished OUT with the same options is kept as it is."),
    restart: bool = restart_option("OUT.checkpoint"),
    force: bool = force_option(),
    backend: str = backend_option(),
    ray_address: str = ray_address_option(),
    task_cpus: float = task_cpus_option(),
    task_gpus: float = task_gpus_option(),
    tensorboard: Path = tensorboard_option(),
    no_tensorboard: bool = no_tensorboard_option(),
    wandb: str = wandb_option(),
) -> None:
    """Train a DDPG agent to centre the camera over the object (the paper's III.C and IV: the cube).

    Example: `retinakit train-agent --steps 3000 --eval-every 1000 --out agent.h5`
    \f
    Actor/critic of Tables III/IV (LayerNorm; the action joins the critic at layer 2), Adam
    1e-4/1e-3, L2 0.01 on the critic, tau 0.001, gamma 0.99, buffer 100k, batch 128, Gaussian
    noise sigma 0.2 scaled 1.0 -> 0.02 over the first 3/4 of training, a running mean/std of the
    state (features: x, y only, unless --standardise-features). Every --eval-every steps,
    --eval-episodes noiseless episodes give a point of the learning curve (saved in the
    artifact and plotted to OUT_curve.png); each seed's agent at its best point is kept beside
    its final one (`retinakit evaluate OUT --snapshot best`, SB3 EvalCallback's best_model);
    the training's diagnostics (Q, losses, actions at the clamp, gradient norms) are kept too:
    `retinakit inspect OUT --diagnostics d.png`. --algo td3 or sac trains SB3's
    TD3 or SAC on the same networks, rates and state statistics instead.

    A features agent on a zoo model: `--state features --like
    model_cards/resnet64_retina/resnet64_retina.h5` takes the model as --vision and its camera
    size (320x200).

    Checkpoints go to OUT.checkpoint/; Ctrl-C or a kill keeps them for --resume. With
    --backend ray and --seeds, every seed trains at once on a Ray worker of its own (each with
    its own checkpoint folder, OUT.checkpoint/seed_S, on storage the workers share).
    TensorBoard event files (SB3's keys, one folder per seed) go to OUT_tb/ unless told.
    """
    from retinakit.agent.train import TrainAgentConfig, train_agent

    taken = like_layer(like)
    taken.pop("locator", None)  # agents train on the oracle or threshold locator
    if chosen(ctx, "state", state, config, "train-agent") == "dynamics":
        taken.pop("vision", None)  # --like MODEL: its features, for a features agent only
    flags = dict(state=state, locator=locator, object=object_, object_scale=object_scale,
                 randomise=parse_factors(randomise), table=table,
                 vision=None if vision is None else str(vision),
                 algo=algo, steps=steps, seeds=parse_seeds(seeds, seed), eval_every=eval_every,
                 eval_episodes=eval_episodes, episode_steps=episode_steps, width=width,
                 height=height, learning_starts=learning_starts, buffer_size=buffer_size,
                 batch_size=batch_size, n_envs=n_envs, gradient_steps=gradient_steps,
                 update=update, standardise_features=standardise_features,
                 torch_threads=torch_threads, device=device, actor_lr=actor_lr,
                 grad_clip=grad_clip, target_policy_noise=target_policy_noise)
    cfg, out = resolve_config(ctx, TrainAgentConfig, "train-agent", flags, config_file=config,
                              like=taken, out=out,
                              params={"seeds": "seeds" if given(ctx, "seeds") else "seed",
                                      "object": "object_"})
    if print_config:
        print_stage("train-agent", cfg, out)
        return
    runner = make_backend(backend, ray_address, cpus=task_cpus, gpus=task_gpus)
    result = train_agent(cfg, out, on_existing=on_existing(resume, restart, force),
                         backend=runner, log_dir=log_dir_of(out, tensorboard, no_tensorboard),
                         wandb=wandb)
    final = result.rewards[:, -1]
    spread = f" ± {final.std():.3f} over {len(final)} seeds" if len(final) > 1 else ""
    minutes = ", ".join(f"seed {s}: {w / 60:.1f} min" for s, w in result.wall_s.items())
    out_console.print(
        f"wrote {result.path}: final mean episode reward {final.mean():+.3f}{spread} "
        f"after {int(result.steps[-1]):,} steps ({minutes})"
    )
    if result.plot:
        out_console.print(f"wrote {result.plot}")


@handle_errors
def bench_agent_command(
    vision: Path = typer.Option(
        None, "--vision", help="A vision_model artifact: also time features."
    ),
    env_steps: int = typer.Option(200, "--env-steps", min=1, help="Timed environment steps."),
    updates: int = typer.Option(200, "--updates", min=1, help="Timed gradient updates."),
    train_steps: int = typer.Option(300, "--train-steps", min=1, help="Timed training-loop steps."),
    image_width: int = typer.Option(
        160, "--image-width", help="Camera width for the threshold run."
    ),
    image_height: int = typer.Option(
        100, "--image-height", help="Camera height for the threshold run."
    ),
    torch_threads: int = typer.Option(
        0, "--threads", help="torch threads (0: every core, or OMP_NUM_THREADS where set)."
    ),
    compare_threads: int = typer.Option(
        0, "--compare-threads", help="Also time the training loop on this many torch threads, "
        "in alternating rounds with --threads (0: no comparison).", min=0,
    ),
    update: str = typer.Option(
        "fused",
        "--update",
        help="retinakit's update to time next to SB3's: fused, compiled or autograd.",
    ),
    n_envs: int = typer.Option(
        1, "--envs", min=1, help="Parallel environments (features: one vision batch per step)."
    ),
    states: str = typer.Option(
        "oracle,threshold,features",
        "--states",
        help="Which to time: oracle, threshold, features (needs --vision), comma-separated.",
    ),
    json_out: Path = bench_json_option(),
) -> None:
    """Environment steps/s, updates/s and training steps/s per state, and minutes per 100k steps.

    Example: `retinakit bench agent --states oracle,threshold --threads 1`
    \f
    The updates are timed twice in the same run, in alternating rounds: SB3's own update
    (TD3.train, DDPG settings) and retinakit's (--update) on the same networks and buffer.
    """
    from retinakit.agent.fast_update import UPDATE_MODES
    from retinakit.agent.states import load_vision_model
    from retinakit.benchmarks.agent import bench_agent, loop_rates_text

    require(
        update in UPDATE_MODES,
        f"--update: expected one of {', '.join(UPDATE_MODES)}, found {update!r}",
    )
    chosen = tuple(s.strip() for s in states.split(",") if s.strip())
    known = ("oracle", "threshold", "features")
    require(
        bool(chosen) and all(s in known for s in chosen),
        f"--states: expected some of {', '.join(known)}, found {states!r}",
    )
    from retinakit.benchmarks.record import machine_state
    from retinakit.threads import cpu_threads

    torch_threads = cpu_threads(torch_threads)  # recorded as the count that ran
    options = {"vision": vision, "image_width": image_width, "image_height": image_height,
               "env_steps": env_steps, "updates": updates, "train_steps": train_steps,
               "threads": torch_threads, "compare_threads": compare_threads, "update": update,
               "envs": n_envs, "states": list(chosen)}
    machine = machine_state()
    model = None if vision is None else load_vision_model(vision)
    results = bench_agent(
        model,
        image_width=image_width,
        image_height=image_height,
        env_steps=env_steps,
        updates=updates,
        train_steps=train_steps,
        torch_threads=torch_threads,
        update=update,
        states=chosen,
        n_envs=n_envs,
        compare_threads=compare_threads,
    )
    save_bench(json_out, "agent", {"rows": results}, options, machine)
    if str(json_out) == "-":
        return
    table = Table(
        title=f"DDPG training rates (batch 128, torch threads {torch_threads}, {n_envs} env(s))"
    )
    columns = (
        "state",
        "dim",
        "env steps/s",
        "SB3 updates/s",
        f"{update} updates/s",
        "x SB3",
        "train steps/s",
        "min / 100k",
    )
    for col in columns:
        table.add_column(col, justify="right")
    for r in results:
        table.add_row(
            r.name,
            str(r.obs_dim),
            f"{r.env_steps_per_s:,.0f}",
            f"{r.stock_updates_per_s:,.0f}",
            f"{r.updates_per_s:,.0f}",
            f"{r.update_speedup:.2f}",
            f"{r.train_steps_per_s:,.1f}",
            f"{r.minutes_per_100k:,.1f}",
        )
    out_console.print(table)
    for r in results:
        stock = r.update_rates["sb3"]
        rates = ", ".join(
            f"{mode} {rate:,.0f}/s ({rate / stock:.2f}x)" for mode, rate in r.update_rates.items()
        )
        out_console.print(f"{r.name}: updates in the same run: {rates}")
        if r.loop_rates_by_threads:
            out_console.print(f"{r.name}: training loop by torch threads, same run: "
                              f"{loop_rates_text(r.loop_rates_by_threads)}")
    out_console.print(
        "updates: SB3's TD3.train and retinakit's on the same networks and buffer, timed in "
        "alternating rounds in this run (matrix floor: the update's matrix products alone, what "
        "no implementation of the same maths can beat on this CPU); train steps: transitions per "
        "second of the whole loop (with N envs, a vector step stores N transitions and takes N "
        "updates, one per transition as with one env: train-agent --gradient-steps -1)"
    )


def register(app: typer.Typer) -> None:
    register_stage(app, "train-agent", train_agent_command)
    register_stage(bench_app, "agent", bench_agent_command,
                   common=("vision", "states", "torch_threads", "n_envs"))
