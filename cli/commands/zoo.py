"""``retinakit zoo``: the reference models shipped in model_cards/ (works offline)."""

from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path

import typer
from rich.table import Table
from rich.text import Text

from retinakit.zoo.replay import REPLAY_EPISODES
from retinakit_cli.app import handle_errors, out_console
from retinakit_cli.stage_options import field_option, register_stage

#: zoo add's settings (a card stage's config).
_CARD = "retinakit.experiments.stages:ZooCardConfig"

zoo_app = typer.Typer(
    help="The model zoo: list, fetch, add and push (Hugging Face model folders) reference models.",
    no_args_is_help=True,
)


def _fmt_metrics(metrics: dict, sep: str = ", ") -> str:
    parts = []
    for key, value in metrics.items():
        if key.endswith("_std"):
            continue
        std = metrics.get(f"{key}_std")
        parts.append(f"{key} {value:.4g}" + (f" ± {std:.3g}" if std is not None else ""))
    return sep.join(parts)


@handle_errors
def zoo_list(
    root: Path = typer.Option(None, help="Zoo folder (default: the shipped model_cards/)."),
    as_json: bool = typer.Option(
        False, "--json", help="Print the entries as JSON (name, kind, description, checkpoint, "
        "card, artifact_id, metrics; checkpoint and card as paths)."),
) -> None:
    """Show the zoo's models with their headline metrics.

    Example: `retinakit zoo list`
    """
    from retinakit.zoo.registry import list_models, zoo_dir

    entries = list_models(root)
    if as_json:
        folder = zoo_dir(root)
        rows = [{**asdict(e), "checkpoint": str(folder / e.checkpoint),
                 "card": str(folder / e.card)} for e in entries]
        typer.echo(json.dumps({"zoo": str(folder), "models": rows}, indent=2))
        return
    if not entries:
        out_console.print("the zoo is empty (add one: retinakit zoo add NAME MODEL.h5 -e EVAL.h5)")
        return
    # One table per kind, a metric per line: fits 80 columns. A name is never cut (one line, as
    # wide as the longest); other cells wrap and never truncate.
    width = max(len(e.name) for e in entries)
    for kind in sorted({e.kind for e in entries}):
        table = Table(title=f"retinakit model zoo: {kind}", title_justify="left")
        table.add_column("name", no_wrap=True, min_width=width)
        table.add_column("metrics", overflow="fold")
        table.add_column("description", overflow="fold", ratio=1)
        for e in entries:
            if e.kind == kind:
                # Text, not markup: a description such as "DDPG on [u, v, x, y]" prints as is.
                table.add_row(Text(e.name), Text(_fmt_metrics(e.metrics, "\n")),
                              Text(e.description))
        out_console.print(table)


@handle_errors
def zoo_get(
    name: str = typer.Argument(..., help="A name from `retinakit zoo list`, a folder written by "
                                         "`zoo push`, or a Hugging Face Hub repo id (owner/name)."),
    out: Path = typer.Option(Path("models"), "--out", "-o", help="Folder to copy into."),
    root: Path = typer.Option(None, help="Zoo folder (default: the shipped model_cards/)."),
    revision: str = typer.Option(
        None, "--revision", help="A Hub repo id's commit hash (required there: what is loaded is "
                                 "what was checked)."),
) -> None:
    """Copy a zoo model into a folder: OUT/NAME.h5 (self-contained: a vision model carries its
    retina) and its card OUT/NAME.md.

    Example: `retinakit zoo get resnet64_retina --out models/`
    \f
    NAME may also be a folder `zoo push` wrote, or a Hub repo id at --revision (downloaded
    through huggingface_hub when a hub is reachable); the checkpoint's sha256 is checked
    against its card's. With no network the shipped zoo works as ever.
    """
    from retinakit.zoo.hub import fetch_model
    from retinakit.zoo.registry import get_model, list_models

    shipped = name in {e.name for e in list_models(root)}
    if shipped or ("/" not in name and not Path(name).exists()):
        written = get_model(name, out, root)  # an unknown name: its error lists the known
    else:
        written = fetch_model(name, out, revision=revision)
    for path in written:
        out_console.print(f"wrote {path}")


@handle_errors
def zoo_push(
    model: str = typer.Argument(..., help="A name from `retinakit zoo list`, or a vision_model "
                                          "or agent artifact."),
    to: Path = typer.Option(..., "--to", help="Folder to write the model repository into."),
    evaluation: list[Path] = typer.Option(
        None, "--evaluation", "-e", help="An artifact file's evaluations (repeatable; the first "
                                         "gives the card's model-index and results.json)."),
    root: Path = typer.Option(None, help="Zoo folder (default: the shipped model_cards/)."),
    with_training_state: bool = typer.Option(
        False, "--with-training-state",
        help="An agent artifact: keep every seed's whole SB3 model (inference-only otherwise)."),
) -> None:
    """Write a model as a Hugging Face model repository folder: README.md (the card, with
    model-index metadata), results.json, config.yml, model.safetensors, the retinakit
    checkpoint and, where the zoo entry has one, replay.mp4. Upload it with `hf upload`; `zoo
    get FOLDER` (or the repo id, --revision) loads it back.

    Example: `retinakit zoo push resnet64_retina --to hub/resnet64_retina`
    """
    from retinakit.zoo.hub import push_model

    result = push_model(model, to, root=root, evaluations=evaluation or [],
                        with_training_state=with_training_state)
    for path in result.files:
        out_console.print(f"wrote {path}")


@handle_errors
def zoo_add(
    name: str = typer.Argument(..., help="Name of the zoo entry."),
    artifact: Path = typer.Argument(..., help="The vision_model or agent artifact."),
    evaluation: list[Path] = typer.Option(
        None, "--evaluation", "-e", help="Evaluation artifacts (repeatable)."
    ),
    description: str = field_option(_CARD, "description", "--description",
                                    help="One line describing the model."),
    root: Path = typer.Option(None, help="Zoo folder (default: the shipped model_cards/)."),
    retina: Path = typer.Option(None, "--retina",
                                help="vision_model: the retina to carry into the zoo when the "
                                     "recorded one is not available."),
    with_training_state: bool = field_option(
        _CARD, "with_training_state", "--with-training-state",
        help="agent: keep every seed's whole SB3 model (critic, targets, optimisers); by "
             "default the zoo copy is inference-only (the primary seed's actor and normaliser, "
             "and a features agent's vision model)."),
    snapshot: str = field_option(
        _CARD, "snapshot", "--snapshot",
        help="agent: the zoo copy's agent: the primary seed's agent at the end of training "
             "(final) or its best snapshot (best: its best noiseless evaluation in training, "
             "SB3 EvalCallback's best_model; the card says which)."),
) -> None:
    """Add (or replace) a model in the zoo, with a card generated from its artifacts.

    Example: `retinakit zoo add my_locator vision.h5 --evaluation eval.h5 --description 'my object'`
    \f
    A vision model on cortical images carries its retina into the zoo, so `zoo get` gives a
    file that runs on camera images by itself.
    """
    from retinakit.zoo.registry import add_model

    entry = add_model(name, artifact, evaluation or [], description, root, retina,
                      with_training_state=with_training_state, snapshot=snapshot)
    out_console.print(f"added {entry.name} ({entry.kind}) -> {entry.checkpoint}, {entry.card}")


@handle_errors
def zoo_replay(
    names: list[str] = typer.Argument(None, help="Zoo entries (default: every one).",
                                      show_default=False),
    episodes: int = typer.Option(REPLAY_EPISODES, "--episodes", min=1,
                                 help="Episodes in the video."),
    root: Path = typer.Option(None, help="Zoo folder (default: the shipped model_cards/)."),
) -> None:
    """Write each entry's replay.mp4 (H.264: camera, cortical and back-projected images, step
    by step) and replay.png (its first episode as a strip) beside its card, and the card's
    Replay section. An agent replays itself; a vision model locates the target for the zoo's
    dynamics agent.

    Example: `retinakit zoo replay ddpg_dynamics --episodes 2`
    """
    from retinakit.zoo.registry import list_models
    from retinakit.zoo.replay import write_replay

    for name in names or [e.name for e in list_models(root)]:
        replay = write_replay(name, root, episodes=episodes, show_progress=True)
        out_console.print(f"wrote {replay.video} and {replay.strip} (mean episode reward "
                          f"{replay.mean_reward:+.3f}); updated {replay.card}")


register_stage(zoo_app, "list", zoo_list)
register_stage(zoo_app, "get", zoo_get, common=("name", "out"))
register_stage(zoo_app, "push", zoo_push, common=("model", "to", "evaluation"))
register_stage(zoo_app, "add", zoo_add, common=("evaluation", "description"))
register_stage(zoo_app, "replay", zoo_replay)


def register(app: typer.Typer) -> None:
    app.add_typer(zoo_app, name="zoo")
