"""The own-object path: `finetune-locator` (retinakit/finetune.py), evaluate's baselines and
camera size, and train-agent's scene options (a features agent trains on the user's object).

The fine-tuning starts from the zoo's any-object locator itself (8k retina, 320x200 camera:
tiny images, so a run of 20 images and one epoch takes seconds) with a pybullet_data mesh the
project uses nowhere else (domino/domino.obj)."""

from __future__ import annotations

from pathlib import Path

import h5py
import pytest
import torch

from retinakit.agent import EvaluateAgentConfig, evaluate_agent
from retinakit.agent.evaluate import BASELINE_FIXATIONS, baseline_configs
from retinakit.agent.train import SCENE_DEFAULTS, TrainAgentConfig, stored_config
from retinakit.artifacts import read_info
from retinakit.errors import ConfigError
from retinakit.finetune import FinetuneLocatorConfig, base_settings, finetune_locator
from retinakit.retina.retina import Retina
from retinakit.vision.api import load, model_retina
from retinakit.zoo.registry import model_file

torch.set_num_threads(1)
MESH = "domino/domino.obj"
BASE = model_file("resnet64_retina_anyobject")
AGENT = model_file("ddpg_dynamics")


def tiny(tmp_path: Path, **kw) -> FinetuneLocatorConfig:
    """20 images, one epoch, no guide agent (random exploration only)."""
    fields = dict(object=MESH, out=str(tmp_path / "locator.h5"), images=20, epochs=1,
                  policy="", num_threads=1)
    return FinetuneLocatorConfig(**{**fields, **kw})


@pytest.fixture(scope="module")
def tuned(tmp_path_factory):
    folder = tmp_path_factory.mktemp("finetune")
    cfg = tiny(folder)
    return cfg, finetune_locator(cfg, progress=False)


def test_the_base_models_settings_are_read_not_retyped(tuned):
    cfg, result = tuned
    base = load(BASE)
    assert result.settings == {"arch": base.architecture, "width": 320, "height": 200,
                               "scale": 0.35, "precision": base.precision}
    model = load(result.path)
    assert (model.architecture, model.image_size, model.cortical_shape) == (
        base.architecture, base.image_size, base.cortical_shape)
    trained = read_info(result.path).config
    assert trained["init_from"] == str(BASE) and trained["arch"] == base.architecture
    assert trained["precision"] == base.precision and trained["epochs"] == 1
    # the images: of the mesh, through the base model's own retina at its scale
    with h5py.File(result.data, "r") as fh:
        assert len(fh["cortical"]) == 20
        assert {o.decode() for o in fh["labels/object"][:]} == {MESH}
        assert float(fh.attrs["cortical_scale"]) == pytest.approx(0.35)
    assert Retina.load(result.retina).computes_same(model_retina(base))
    assert result.data.parent == Path(cfg.out).with_name("locator_work")


def test_an_existing_output_is_refused_then_kept_by_resume(tuned):
    cfg, result = tuned
    first = read_info(result.path).id
    with pytest.raises(ConfigError, match="--resume"):
        finetune_locator(cfg, progress=False)
    again = finetune_locator(cfg, on_existing="resume", progress=False)
    assert read_info(again.path).id == first  # finished with the same options: kept


def test_bad_inputs_fail_in_one_line_before_any_work(tmp_path):
    for kw, message in (
        ({"object": "no/such/mesh.obj"}, "no such file"),
        ({"base": "no_such_model"}, "not a zoo model"),
        ({"policy": "no_such_agent"}, "not a zoo model"),
        ({"images": 2}, "--images"),
        ({"object": ""}, "MESH"),
    ):
        with pytest.raises(ConfigError, match=message):
            finetune_locator(tiny(tmp_path, **kw), progress=False)
    assert not (tmp_path / "locator_work").exists() and not (tmp_path / "locator.h5").exists()
    with pytest.raises(ConfigError, match="starts from a retina locator"):
        base_settings(model_file("resnet64_downscale"))


def test_baselines_are_the_oracle_and_the_zoo_locator_on_the_same_episodes(tuned):
    _, result = tuned
    mine = EvaluateAgentConfig(agent=str(AGENT), locator="vision", vision=str(result.path),
                               episodes=3, object=MESH, table="train", seed=7)
    found = baseline_configs(mine, (320, 200))
    assert list(found) == ["oracle", "zoo locator"]
    oracle, zoo = found["oracle"], found["zoo locator"]
    for baseline in found.values():  # the same episodes: seeds, objects, scene
        assert (baseline.seed, baseline.episodes, baseline.object, baseline.table) == (
            7, 3, MESH, "train")
    assert (oracle.agent, oracle.locator, oracle.vision, oracle.width) == (
        str(AGENT), "oracle", None, 320)
    assert (zoo.locator, Path(zoo.vision), zoo.fixations) == ("vision", BASE, BASELINE_FIXATIONS)
    # the zoo's pair is its own zoo baseline; an oracle run is its own oracle baseline
    same = EvaluateAgentConfig(agent=str(AGENT), locator="vision", vision=str(BASE))
    assert list(baseline_configs(same, (320, 200))) == ["oracle"]
    oracle_run = EvaluateAgentConfig(agent=str(AGENT), locator="oracle")
    assert list(baseline_configs(oracle_run, (1280, 800))) == ["zoo locator"]


def test_a_vision_locator_sets_the_camera_size(tuned):
    """The zoo's dynamics agent was trained at 1280x800, its locators at 320x200: without
    --width/--height the locator's size is used, not refused."""
    _, result = tuned
    run = evaluate_agent(EvaluateAgentConfig(agent=str(AGENT), locator="vision",
                                             vision=str(result.path), episodes=1, object=MESH),
                         show_progress=False)
    assert (run.metrics["image_width"], run.metrics["image_height"]) == (320, 200)
    # a camera it was not made for is refused before the evaluation file is begun
    out = Path(result.path).with_name("refused_eval.h5")
    with pytest.raises(ConfigError, match="expects 320x200 camera images"):
        evaluate_agent(EvaluateAgentConfig(agent=str(AGENT), locator="vision",
                                           vision=str(result.path), episodes=1, object=MESH,
                                           width=640, height=400), out=out)
    assert not out.exists() and not out.with_name(out.name + ".partial").exists()
    assert not list(out.parent.glob("refused_eval*"))


def test_train_agent_scene_options_are_stored_only_off_the_papers_scene():
    paper = stored_config(TrainAgentConfig())
    assert not set(SCENE_DEFAULTS) & set(paper)  # older checkpoints stay resumable
    mine = stored_config(TrainAgentConfig(object=MESH, randomise=("light", "camera"),
                                          table="train", object_scale=0.5))
    assert (mine["object"], mine["randomise"], mine["table"], mine["object_scale"]) == (
        MESH, ["light", "camera"], "train", 0.5)
    with pytest.raises(ConfigError, match="randomise"):
        TrainAgentConfig(randomise=("weather",))
