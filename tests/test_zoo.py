"""Model zoo: exports match PyTorch, cards hold the evaluation's metrics, zoo list/get offline."""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np
import onnxruntime as ort
import pytest
import torch
from typer.testing import CliRunner

from retinakit.artifacts import read_info
from retinakit.errors import ConfigError
from retinakit.vision import (
    EvaluateVisionConfig,
    evaluate_vision,
    load,
    train_vision,
)
from retinakit.zoo import ExportConfig, export_model, get_model, list_models, model_card
from retinakit.zoo.registry import add_model
from retinakit_cli.main import app
from tests.test_vision_train import collect_and_convert, tiny_config

torch.set_num_threads(1)
runner = CliRunner()
ZOO = Path(__file__).resolve().parents[1] / "model_cards"


def read_metrics(path: Path) -> dict:
    """The metrics an evaluation artifact records."""
    with h5py.File(path, "r") as fh:
        return json.loads(fh.attrs["metrics"])


def run_exported(fmt: str, path: Path, inputs: np.ndarray) -> np.ndarray:
    """Run an exported file the way a user outside retinakit would."""
    if fmt == "torchscript":
        return torch.jit.load(str(path))(torch.from_numpy(inputs)).numpy()
    session = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    return session.run(None, {"input": inputs})[0]


@pytest.fixture(scope="module")
def vision(tmp_path_factory) -> dict[str, Path]:
    """A tiny real ResNet128 trained on a tiny collect + convert, and its evaluation."""
    folder = tmp_path_factory.mktemp("zoo")
    cortical = collect_and_convert(folder, n=120)
    model = train_vision(
        tiny_config(cortical, folder / "vision.h5", epochs=1), show_progress=False
    ).path
    evaluation = folder / "vision_eval.h5"
    evaluate_vision(
        EvaluateVisionConfig(
            model=str(model), data=str(cortical), out=str(evaluation), device="cpu", num_threads=1
        ),
        show_progress=False,
    )
    return {"folder": folder, "cortical": cortical, "model": model, "evaluation": evaluation}


@pytest.mark.parametrize("fmt", ["torchscript", "onnx"])
def test_vision_export_matches_pytorch(vision, tmp_path, fmt):
    result = export_model(
        ExportConfig(artifact=str(vision["model"]), format=fmt, out=str(tmp_path))
    )
    assert result.path.exists() and result.card.exists()
    assert result.max_abs_diff <= 1e-5
    # Independently: the exported file on fresh inputs against the loaded PyTorch model.
    model = load(vision["model"])
    h, w = model.cortical_shape
    x = np.random.default_rng(5).integers(0, 256, (3, h, w, 3), dtype=np.uint8)
    expected = model.predict_cortical(x)
    got = run_exported(fmt, result.path, x)
    np.testing.assert_allclose(got, expected, atol=1e-5)


def test_export_of_a_bf16_model_says_how_far_it_is_from_bf16_inference(vision, tmp_path):
    model = train_vision(tiny_config(vision["cortical"], tmp_path / "bf16.h5", epochs=1,
                                     precision="bf16"), show_progress=False).path
    result = export_model(ExportConfig(artifact=str(model), out=str(tmp_path / "x")))
    assert result.max_abs_diff <= 1e-5  # the export is the fp32 network, exactly
    assert result.trained_precision_diff is not None and result.trained_precision_diff > 0
    fp32 = export_model(ExportConfig(artifact=str(vision["model"]), out=str(tmp_path / "y")))
    assert fp32.trained_precision_diff is None


def test_vision_export_of_features(vision, tmp_path):
    result = export_model(
        ExportConfig(artifact=str(vision["model"]), output="features", out=str(tmp_path))
    )
    assert result.output_shape == (4, 128)
    assert result.path.name.endswith("_features.pt")


@pytest.mark.parametrize("fmt", ["torchscript", "onnx"])
def test_vision_export_with_retina_takes_camera_images(vision, tmp_path, fmt):
    # ONNX too: the retina's sparse sampling sums repeated rows (ScatterElements-add), where an
    # index_add exported to an overwriting scatter and differed by 0.16 (issue #61)
    result = export_model(ExportConfig(artifact=str(vision["model"]), with_retina=True,
                                       out=str(tmp_path), format=fmt))
    assert result.max_abs_diff <= 1e-4
    model = load(vision["model"])
    width, height = model.image_size
    assert result.input_shape == (4, height, width, 3)
    images = np.random.default_rng(1).integers(0, 256, (2, height, width, 3), dtype=np.uint8)
    got = run_exported(fmt, result.path, images)
    # Gather/index-add sums in another order than the sparse kernels, so a rounded cortical
    # pixel may differ by one grey level: close, not bit-equal, to the library's path.
    np.testing.assert_allclose(got, model.predict_images(images), atol=2e-3)


def test_exports_have_the_users_usual_permissions(vision, tmp_path):
    import os
    import stat

    mask = os.umask(0o022)
    try:
        result = export_model(ExportConfig(artifact=str(vision["model"]), out=str(tmp_path)))
    finally:
        os.umask(mask)
    assert stat.S_IMODE(result.path.stat().st_mode) == 0o644  # not mkstemp's 0600


def test_a_zoo_retina_model_exports_to_onnx_with_its_retina(tmp_path):
    result = export_model(ExportConfig(
        artifact=str(ZOO / "resnet64_retina" / "resnet64_retina.h5"), format="onnx",
        with_retina=True, out=str(tmp_path), batch=2))
    assert result.max_abs_diff <= 1e-4 and result.input_shape == (2, 200, 320, 3)


def test_export_refuses_a_bad_format(vision, tmp_path):
    with pytest.raises(ConfigError, match="--format must be one of torchscript, onnx"):
        export_model(
            ExportConfig(artifact=str(vision["model"]), format="tflite", out=str(tmp_path))
        )


def test_card_holds_the_evaluation_metrics(vision, tmp_path):
    metrics = read_metrics(vision["evaluation"])
    card = model_card(vision["model"], [vision["evaluation"]], name="tiny", out=tmp_path / "c.md")
    assert (tmp_path / "c.md").read_text() == card
    info = read_info(vision["model"])
    assert card.startswith("---\nlibrary_name: retinakit")
    for section in (
        "## Model details",
        "## Intended use and limits",
        "## How to get started",
        "## Training data",
        "## Training procedure and hyperparameters",
        "## Evaluation",
        "## Compute",
        "## How to reproduce",
        "## Citation",
    ):
        assert section in card
    assert info.id in card
    assert f"| mae | {metrics['mae']:.4g} |" in card
    assert f"| mse | {metrics['mse']:.4g} |" in card
    cortical = read_info(vision["cortical"])
    assert cortical.id in card
    assert "retinakit train-vision" in card and "--arch resnet128 --epochs 1" in card
    assert f"retinakit train-vision {vision['cortical'].name} --arch" in card  # its data file


def test_a_card_names_no_folder_of_the_machine_that_made_it(vision, tmp_path):
    """The fixture's files live under an absolute temporary folder (its evaluation's protocol
    records them so): the card cuts every such path to the file's name, and its get-started
    runs the model as a locator on the cube it was trained on."""
    from tests.test_zoo_cards import ABSOLUTE, get_started_commands, option

    card = model_card(vision["model"], [vision["evaluation"]], name="tiny")
    assert str(vision["folder"]) in json.dumps(read_info(vision["evaluation"]).config)
    assert str(vision["folder"]) not in card and not ABSOLUTE.search(card)
    assert f'"model": "{vision["model"].name}"' in card
    evaluate = next(c for c in get_started_commands(card) if c[1] == "evaluate")
    assert option(evaluate, "--vision") == "models/tiny.h5"
    assert option(evaluate, "--object") == "cube"


def test_card_says_when_a_resume_ran_other_code(vision, tmp_path):
    import json
    import shutil

    import h5py

    from retinakit.artifacts import RESUMED_SOFTWARE_ATTR

    model = tmp_path / "resumed.h5"
    shutil.copy(vision["model"], model)
    with h5py.File(model, "a") as f:
        f.attrs[RESUMED_SOFTWARE_ATTR] = json.dumps(
            [{"git_commit": "abc123", "utc": "2026-12-18T03:19:00+00:00"}])
    card = model_card(model, [], name="tiny", out=tmp_path / "c.md")
    assert "| resumed under git commit | abc123 (2026-12-18T03:19:00+00:00) |" in card


def test_zoo_add_list_get_offline(vision, tmp_path):
    root = tmp_path / "zoo"
    entry = add_model("tiny_resnet128", vision["model"], [vision["evaluation"]], "test model", root)
    assert entry.kind == "vision_model"
    assert set(entry.metrics) == {"mae", "mean_error_px", "mse"}
    assert [e.name for e in list_models(root)] == ["tiny_resnet128"]
    # the card opens with the entry's description (how to use the model)
    card = (root / "tiny_resnet128" / "README.md").read_text()
    assert card.split("# tiny_resnet128\n", 1)[1].startswith("\ntest model\n\n## Model details")
    # The zoo copy has no resumable checkpoint, but loads and predicts identically.
    copied = get_model("tiny_resnet128", tmp_path / "out", root)
    assert [p.name for p in copied] == ["tiny_resnet128.h5", "tiny_resnet128.md"]
    original, copy = load(vision["model"]), load(copied[0])
    x = np.random.default_rng(0).integers(0, 256, (2, *original.cortical_shape, 3), dtype=np.uint8)
    np.testing.assert_array_equal(original.predict_cortical(x), copy.predict_cortical(x))
    with pytest.raises(ConfigError, match="no model 'nope' in the zoo"):
        get_model("nope", tmp_path, root)

    listed = runner.invoke(app, ["zoo", "list", "--root", str(root)])
    assert listed.exit_code == 0 and "tiny_resnet128" in listed.output and "mae" in listed.output
    got = runner.invoke(
        app, ["zoo", "get", "tiny_resnet128", "--out", str(tmp_path / "o2"), "--root", str(root)]
    )
    assert got.exit_code == 0 and (tmp_path / "o2" / "tiny_resnet128.h5").exists()


def test_zoo_vision_model_is_self_contained(vision, tmp_path, monkeypatch):
    """`zoo get` + the vision locator in an empty folder, with the training run's files gone:
    the zoo copy carries its retina. A second model's card does not replace the first's."""
    import shutil

    run = tmp_path / "run"
    shutil.copytree(vision["model"].parent, run)
    root = tmp_path / "zoo"
    add_model("tiny", run / "vision.h5", [run / "vision_eval.h5"], "", root)
    add_model("tiny_again", run / "vision.h5", [], "", root)
    shutil.rmtree(run)  # the retina, the data and the original model are gone now
    empty = tmp_path / "empty"
    for name in ("tiny", "tiny_again"):
        assert runner.invoke(app, ["zoo", "get", name, "--out", str(empty), "--root",
                                   str(root)]).exit_code == 0
    assert sorted(p.name for p in empty.iterdir()) == [
        "tiny.h5", "tiny.md", "tiny_again.h5", "tiny_again.md"]
    assert "\n# tiny\n" in (empty / "tiny.md").read_text()
    assert "\n# tiny_again\n" in (empty / "tiny_again.md").read_text()
    model = load(empty / "tiny.h5")
    assert model.carries_retina
    images = np.random.default_rng(1).integers(0, 256, (2, 64, 96, 3), dtype=np.uint8)
    assert model.predict_images(images).shape == (2, 2)
    # the agent evaluation with the vision locator, run from the empty folder
    from retinakit.agent import TrainAgentConfig, train_agent

    agent = train_agent(TrainAgentConfig(steps=60, learning_starts=30, eval_every=60,
                                         eval_episodes=1, buffer_size=200, batch_size=16),
                        tmp_path / "agent.h5", show_progress=False).path
    monkeypatch.chdir(empty)
    result = runner.invoke(app, ["evaluate", str(agent), "--locator", "vision", "--vision",
                                 "tiny.h5", "--width", "96", "--height", "64", "--episodes", "2"])
    assert result.exit_code == 0, result.output
    assert "episode reward (Table V)" in result.output


def _card_section(card: str, heading: str) -> str:
    start = card.index(heading)
    return card[start:card.index("\n## ", start + 1)]


def test_a_card_made_again_without_the_data_still_says_what_it_learnt_from(
        vision, tmp_path, monkeypatch):
    """`zoo add` records each parent's summary in the zoo copy: a card regenerated from that
    copy where the training data is gone (a new machine) keeps its data rows and limits."""
    import retinakit.zoo.cards as cards

    first = add_model("tiny", vision["model"], [vision["evaluation"]], "", tmp_path / "a")
    copy = tmp_path / "copy.h5"
    copy.write_bytes((tmp_path / "a" / first.checkpoint).read_bytes())
    before = (tmp_path / "a" / first.card).read_text()
    monkeypatch.setattr(cards, "locate_parent", lambda record, folder: None)  # the data is gone
    again = add_model("tiny", copy, [vision["evaluation"]], "", tmp_path / "b")
    after = (tmp_path / "b" / again.card).read_text()
    for heading in ("## Training data", "## Intended use and limits"):
        assert _card_section(after, heading) == _card_section(before, heading)
    assert "(file not present)" not in after
    with h5py.File(copy, "a") as fh:  # without the record, the card can only say it is gone
        del fh.attrs["parent_summaries"]
    add_model("tiny", copy, [], "", tmp_path / "c")
    assert "(file not present)" in (tmp_path / "c" / again.card).read_text()


def test_zoo_add_needs_the_retina(vision, tmp_path):
    retina = vision["model"].parent / "retina.h5"
    hidden = tmp_path / "rebuilt_retina.h5"
    retina.rename(hidden)  # the recorded retina is gone (put back below)
    try:
        with pytest.raises(ConfigError, match="a zoo model must carry it; pass --retina"):
            add_model("tiny", vision["model"], [], "", tmp_path / "zoo")
        add_model("tiny", vision["model"], [], "", tmp_path / "zoo", retina=hidden)
    finally:
        hidden.rename(retina)
    assert load(tmp_path / "zoo" / "tiny" / "tiny.h5").carries_retina


def test_export_command_prints_the_difference(vision, tmp_path):
    result = runner.invoke(
        app, ["export", str(vision["model"]), "--format", "onnx", "--out", str(tmp_path)]
    )
    assert result.exit_code == 0, result.output
    assert "max |difference| to PyTorch" in result.output
    exported = next(tmp_path.glob("*.onnx"))
    before = exported.read_bytes()
    args = ["export", str(vision["model"]), "--format", "onnx", "--out", str(tmp_path)]
    again = runner.invoke(app, args)  # a second export over the first: refused, untouched
    assert again.exit_code == 1 and f"{exported} exists" in again.output
    assert "--force replaces it" in again.output and exported.read_bytes() == before
    assert runner.invoke(app, [*args, "--force"]).exit_code == 0


@pytest.fixture(scope="module")
def agent(tmp_path_factory) -> dict[str, Path]:
    """A short real DDPG run on dynamics and its Table V-protocol evaluation."""
    from retinakit.agent import EvaluateAgentConfig, TrainAgentConfig, evaluate_agent, train_agent
    from retinakit.agent.evaluate import write_agent_evaluation

    folder = tmp_path_factory.mktemp("zoo_agent")
    cfg = TrainAgentConfig(
        steps=300,
        learning_starts=100,
        eval_every=300,
        eval_episodes=2,
        buffer_size=1000,
        batch_size=32,
    )
    path = train_agent(cfg, folder / "agent.h5", show_progress=False).path
    evaluation = folder / "agent_eval.h5"
    eval_cfg = EvaluateAgentConfig(agent=str(path), episodes=5)
    result = evaluate_agent(eval_cfg, show_progress=False)
    write_agent_evaluation(eval_cfg, result, evaluation)
    return {"model": path, "evaluation": evaluation}


@pytest.mark.parametrize("fmt", ["torchscript", "onnx"])
def test_agent_export_folds_the_normaliser(agent, tmp_path, fmt):
    from retinakit.agent import load as load_agent

    result = export_model(ExportConfig(artifact=str(agent["model"]), format=fmt, out=str(tmp_path)))
    assert result.max_abs_diff <= 1e-5
    assert result.input_shape == (4, 4) and result.output_shape == (4, 2)
    states = np.random.default_rng(3).uniform(-1, 1, (6, 4)).astype(np.float32)
    expected, _ = load_agent(agent["model"]).predict(states)
    got = run_exported(fmt, result.path, states)
    np.testing.assert_allclose(got, expected, atol=1e-5)


def test_agent_card_and_zoo_entry(agent, tmp_path):
    metrics = read_metrics(agent["evaluation"])
    card = model_card(agent["model"], [agent["evaluation"]], name="ddpg")
    assert "retinakit train-agent" in card and "--steps 300" in card
    assert f"| mean_reward | {metrics['mean_reward']:.4g} ± {metrics['std_reward']:.4g} |" in card
    entry = add_model("ddpg", agent["model"], [agent["evaluation"]], root=tmp_path)
    assert entry.metrics["mean_reward"] == metrics["mean_reward"]
    assert entry.metrics["mean_reward_std"] == metrics["std_reward"]
    assert "success_rate" in entry.metrics


def test_zoo_replay_writes_a_video_a_strip_and_the_cards_section(agent, vision, tmp_path):
    from retinakit.video import read_video
    from retinakit.zoo.replay import LOCATOR_AGENT, REPLAY_STRIP, REPLAY_VIDEO

    root = tmp_path / "zoo"
    add_model(LOCATOR_AGENT, agent["model"], [agent["evaluation"]], root=root)
    res = runner.invoke(app, ["zoo", "replay", LOCATOR_AGENT, "--episodes", "1", "--root",
                              str(root)])
    assert res.exit_code == 0, res.output
    folder = root / LOCATOR_AGENT
    frames, meta = read_video(folder / REPLAY_VIDEO)
    assert meta["codec"] == "h264" and len(frames) == 6  # the reset and 5 steps
    assert not np.array_equal(frames[0], frames[-1])
    assert (folder / REPLAY_STRIP).stat().st_size < 500_000
    card = (folder / "README.md").read_text()
    assert f"![{LOCATOR_AGENT}: the first episode, step by step]({REPLAY_STRIP})" in card
    assert card.index("## Replay") < card.index("## Evaluation")
    # a card made again keeps its replay, once
    add_model(LOCATOR_AGENT, agent["model"], [agent["evaluation"]], root=root)
    again = (folder / "README.md").read_text()
    assert again.count("## Replay") == 1 and "writes both again.\n\n## Evaluation" in again
    # a vision model replays as the locator of the zoo's dynamics agent, through its retina
    add_model("tiny_vision", vision["model"], [], root=root)
    from retinakit.zoo.replay import write_replay

    replay = write_replay("tiny_vision", root, episodes=1)
    frames, _ = read_video(replay.video)
    assert len(frames) == 6 and "locates it" in replay.card.read_text()
    with pytest.raises(ConfigError, match="not in the zoo"):
        write_replay("nothing", root)


def test_card_metrics_show_each_input_of_a_merged_dataset():
    from retinakit.zoo.cards import _metrics_rows

    rows = dict(_metrics_rows({
        "mae": 0.02, "by_source": [
            {"source": 0, "input": "runs/a/cortical.h5", "n": 10, "mae": 0.0125,
             "mean_error_px": 3.5},
            {"source": 1, "input": "runs/a/guided.h5", "n": 4, "mae": 0.5, "mean_error_px": 1.0},
        ],
    }))
    assert rows["mae"] == "0.02" and "by_source" not in rows
    assert rows["mae (cortical.h5)"] == "0.0125" and rows["n (guided.h5)"] == "4"
    assert rows["mean_error_px (guided.h5)"] == "1"


def test_shipped_zoo_list_json_and_80_columns():
    """`zoo list --json` is the index, machine-readable; the table never cuts a name or a
    description in an 80-column terminal (nor reads "[u, v, x, y]" as markup)."""
    from retinakit.zoo.registry import ZOO_DIR

    entries = list_models()
    as_json = runner.invoke(app, ["zoo", "list", "--json"])
    assert as_json.exit_code == 0, as_json.output
    listed = json.loads(as_json.output)
    assert listed["zoo"] == str(ZOO_DIR)
    assert [m["name"] for m in listed["models"]] == [e.name for e in entries]
    for row, entry in zip(listed["models"], entries, strict=True):
        assert row["metrics"] == entry.metrics and row["kind"] == entry.kind
        assert row["checkpoint"] == str(ZOO_DIR / entry.checkpoint)
        assert Path(row["checkpoint"]).is_file() and Path(row["card"]).is_file()
    table = runner.invoke(app, ["zoo", "list"], env={"COLUMNS": "80"})
    assert table.exit_code == 0
    lines = table.output.splitlines()
    assert max(len(line) for line in lines) <= 80 and "…" not in table.output
    for entry in entries:  # every name whole on one line
        assert any(f"│ {entry.name} " in line for line in lines), entry.name
    words = " ".join(line.strip("│ ").replace("│", " ") for line in lines).split()
    assert "[u," in words  # the dynamics agent's description, "DDPG on [u, v, x, y], ..."


def test_a_retina_from_a_shipped_tessellation_is_carried_as_its_recipe(tmp_path):
    """The 50k retina is ~20 MB: a vision model carries a retina it can build again from the
    shipped tessellation as its recipe (checked by fingerprint), any other whole."""
    import json

    import h5py

    from retinakit.errors import ArtifactError
    from retinakit.retina.build import RetinaBuildConfig, build_retina
    from retinakit.vision.store import read_retina, write_retina

    path, retina = build_retina(RetinaBuildConfig(out=str(tmp_path / "r.h5"), nodes=8000,
                                                  seed=0, width=96, height=64),
                                show_progress=False)
    with h5py.File(tmp_path / "m.h5", "w") as fh:
        write_retina(fh, path)
        assert fh["retina"].attrs["recipe"] == "rebuild" and "nodes" not in fh["retina"]
        assert read_retina(fh).fingerprint() == retina.fingerprint()
        write_retina(fh, path, by_recipe=False)  # carried whole
        assert "nodes" in fh["retina"] and "recipe" not in fh["retina"].attrs
        assert read_retina(fh).fingerprint() == retina.fingerprint()
        write_retina(fh, path)
        config = json.loads(fh["retina"].attrs["retina_config"])
        fh["retina"].attrs["retina_config"] = json.dumps({**config, "min_width": 5})
        with pytest.raises(ArtifactError, match="gave another retina"):
            read_retina(fh)


def test_a_recipe_written_on_another_cpu_is_checked_by_its_probe(tmp_path):
    """A recipe built on another CPU rounds its cortical node positions a few ulps apart, so
    its fingerprint differs there (the zoo's any-object model did not load on a new machine):
    the model also carries the retina's probe response, and a rebuild that computes the same
    images within PROBE_TOLERANCE is accepted; one that does not is refused."""
    from retinakit.errors import ArtifactError
    from retinakit.retina.build import RetinaBuildConfig, build_retina
    from retinakit.retina.retina import PROBE_TOLERANCE
    from retinakit.vision.store import read_retina, write_retina

    path, retina = build_retina(RetinaBuildConfig(out=str(tmp_path / "r.h5"), nodes=8000,
                                                  seed=0, width=96, height=64),
                                show_progress=False)
    with h5py.File(tmp_path / "m.h5", "w") as fh:
        write_retina(fh, path)
        probe = fh["retina/probe"][()]
        assert probe.shape == retina.cortical_shape and probe.dtype == np.float32
        fh["retina"].attrs["fingerprint"] = "0" * 64  # what the writing machine's build gave
        assert read_retina(fh).fingerprint() == retina.fingerprint()
        fh["retina/probe"][0, 0] += 10 * PROBE_TOLERANCE  # now it computed other images
        with pytest.raises(ArtifactError, match="gave another retina"):
            read_retina(fh)


def test_computes_same_tolerates_rounding_not_another_retina():
    """Two builds whose cortical node positions differ by float rounding compute the same
    images (fingerprints differ); a retina fixating one pixel to the right does not."""
    from retinakit.retina.cortical import CorticalMap, matrix_from_nodes
    from retinakit.retina.retina import Retina

    def build(x):
        return Retina.build("8k", (96, 64), (x, 31.5))

    retina = build(47.5)
    nodes = retina.cortex.nodes * (1 + 1e-15)  # a few ulps, as another CPU's numpy gives
    matrix, coverage = matrix_from_nodes(nodes, retina.cortex.shape, retina.visible)
    cortex = CorticalMap(nodes, retina.cortex.hemifield, retina.cortex.shape, matrix, coverage)
    rounded = Retina(retina.table, retina.config, retina.sampling_matrix, retina.box, cortex)
    assert rounded.fingerprint() != retina.fingerprint()
    assert rounded.computes_same(retina) and retina.computes_same(rounded.probe_response())
    assert not build(48.5).computes_same(retina)


def test_every_zoo_vision_model_carries_a_retina_that_loads_here():
    """`zoo get` + evaluate on a fresh machine: each zoo vision model's retina (whole, or its
    recipe built again here) is there and computes what the model was trained with."""
    from retinakit.vision.store import read_retina
    from retinakit.zoo.registry import ZOO_DIR

    checked = 0
    for entry in list_models():
        if entry.kind != "vision_model":
            continue
        with h5py.File(ZOO_DIR / entry.checkpoint) as fh:
            if fh.attrs["transform"] != "retina":
                continue
            retina = read_retina(fh)  # raises where a rebuild computes other images
            assert retina.image_size == (int(fh.attrs["image_width"]),
                                         int(fh.attrs["image_height"])), entry.name
            checked += 1
    assert checked >= 3  # resnet64_retina, resnet128_retina, resnet64_retina_anyobject
