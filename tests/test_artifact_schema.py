"""retinakit.artifact_schema says what the writers write: a real file of every kind (written
here at a tiny size, and the shipped zoo and result files) has every dataset and attribute the
schema says it always has, and nothing the schema does not list."""

from __future__ import annotations

from pathlib import Path

import h5py
import pytest
import torch

from retinakit.artifact_schema import COMMON_ATTRIBUTES, SCHEMAS, schema_of
from retinakit.artifacts import SCHEMA_VERSIONS

torch.set_num_threads(1)
ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def written(tmp_path_factory) -> dict[str, Path]:
    """One file of each layout, made by the stages themselves at a tiny size."""
    from retinakit.agent import EvaluateAgentConfig, TrainAgentConfig, evaluate_agent, train_agent
    from retinakit.agent.evaluate import write_agent_evaluation
    from retinakit.data.convert import ConvertConfig, convert
    from retinakit.data.merge import merge
    from retinakit.vision import EvaluateVisionConfig, evaluate_vision, train_vision
    from tests.test_vision_train import collect_and_convert, tiny_config

    f = tmp_path_factory.mktemp("schema")
    collect_and_convert(f, n=20)
    convert(ConvertConfig(images=str(f / "images.h5"), out=str(f / "downscaled.h5"),
                          transform="downscale", like=str(f / "cortical.h5")),
            show_progress=False)
    merge([f / "images.h5", f / "images.h5"], f / "merged.h5", progress=False)
    train_vision(tiny_config(f / "cortical.h5", f / "vision.h5", epochs=1, arch="resnet64"),
                 show_progress=False)
    evaluate_vision(EvaluateVisionConfig(model=str(f / "vision.h5"), data=str(f / "cortical.h5"),
                                         out=str(f / "vision_eval.h5"), device="cpu",
                                         num_threads=1), show_progress=False)
    train_agent(TrainAgentConfig(steps=120, learning_starts=60, eval_every=120, eval_episodes=1,
                                 buffer_size=200, batch_size=16), f / "agent.h5",
                show_progress=False)
    cfg = EvaluateAgentConfig(agent=str(f / "agent.h5"), episodes=2)
    write_agent_evaluation(cfg, evaluate_agent(cfg, show_progress=False), f / "agent_eval.h5")
    return {name: f / f"{name}.h5" for name in ("images", "retina", "cortical", "downscaled",
                                                "merged", "vision", "vision_eval", "agent",
                                                "agent_eval")}


def shipped() -> list[Path]:
    """The zoo's copies (vision models with their retina, inference-only agents) and one
    shipped evaluation of each subject."""
    files = sorted((ROOT / "model_cards").glob("*/*.h5"))
    files += [ROOT / "results/tracking/anyobject_random_test_5cm.h5",
              ROOT / "results/anyobject/anyobject_textured/objects.h5"]
    return [p for p in files if p.exists()]


def check(path: Path) -> None:
    with h5py.File(path, "r") as fh:
        kind = fh.attrs["kind"]
        schema = schema_of(kind)
        nodes: list[str] = []
        datasets: list[str] = []

        def visit(name: str, node) -> None:  # returns None: visititems goes on
            nodes.append(name)
            if isinstance(node, h5py.Dataset):
                datasets.append(name)

        fh.visititems(visit)
        attrs = list(fh.attrs)
    unlisted = [d for d in datasets if not any(e.matches(d) for e in schema.datasets)]
    assert not unlisted, f"{path.name} ({kind}): datasets the schema does not list: {unlisted}"
    missing = [e.path for e in schema.datasets if e.always
               and not any(e.matches(n) for n in nodes)]
    assert not missing, f"{path.name} ({kind}): datasets it should always have: {missing}"
    entries = (*COMMON_ATTRIBUTES, *schema.attributes)
    unlisted = [a for a in attrs if not any(e.matches(a) for e in entries)]
    assert not unlisted, f"{path.name} ({kind}): attributes the schema does not list: {unlisted}"
    missing = [e.path for e in entries if e.always and e.path not in attrs]
    assert not missing, f"{path.name} ({kind}): attributes it should always have: {missing}"


def test_every_kind_has_a_schema():
    assert set(SCHEMAS) == set(SCHEMA_VERSIONS)
    for schema in SCHEMAS.values():
        assert schema.datasets and schema.summary and schema.written_by
        assert all(e.what for e in (*schema.datasets, *schema.attributes))


@pytest.mark.parametrize("name", ["images", "retina", "cortical", "downscaled", "merged",
                                  "vision", "vision_eval", "agent", "agent_eval"])
def test_a_written_file_is_what_its_schema_says(written, name):
    check(written[name])


@pytest.mark.parametrize("path", shipped(), ids=lambda p: p.stem)
def test_a_shipped_file_is_what_its_schema_says(path):
    check(path)
