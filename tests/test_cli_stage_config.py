"""Every stage command's ``--config FILE.yaml``, ``--print-config`` and ``--like ARTIFACT`` (#54):
the file is an experiment's stage block or a bare mapping of the config's fields, flags given on
the command line override it (a flag left at its default does not), bad keys are one line with a
did-you-mean, and ``--like`` takes the camera, retina and scale a zoo model records."""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest
import yaml
from typer.testing import CliRunner

from retinakit_cli.main import app
from tests.cli_entry import COMMAND, ROOT

MODEL = ROOT / "model_cards" / "resnet64_retina" / "resnet64_retina.h5"


def _run(*argv: str) -> tuple[int, str, str]:
    result = CliRunner().invoke(app, [str(a) for a in argv])
    return result.exit_code, result.stdout, result.stderr


def _printed(*argv: str) -> dict:
    code, out, err = _run(*argv, "--print-config")
    assert code == 0, out + err
    return yaml.safe_load(out)


def test_print_config_round_trips_and_flags_override_the_file(tmp_path: Path) -> None:
    block = _printed("convert", "images.h5", "--scale", "0.5", "--batch-size", "4")
    assert block["run"] == "convert" and block["out"] == "cortical.h5"
    assert block["config"]["scale"] == 0.5 and block["inputs"]["images"] == "images.h5"
    path = tmp_path / "convert.yaml"
    path.write_text(yaml.safe_dump(block))
    assert _printed("convert", "--config", path) == block  # read back as it was printed
    # a flag left at its default does not override the file; one given does, even the default
    assert _printed("convert", "--config", path, "--out", "x.h5")["config"]["scale"] == 0.5
    again = _printed("convert", "--config", path, "--scale", "0.7", "--out", "x.h5")
    assert again["config"]["scale"] == 0.7 and again["out"] == "x.h5"
    assert again["config"]["batch_size"] == 4


def test_a_bare_mapping_and_a_stage_block_with_inputs(tmp_path: Path) -> None:
    bare = tmp_path / "bare.yaml"
    bare.write_text("epochs: 3\nlr: 0.001\n")
    block = _printed("train-vision", "data.h5", "--config", bare)
    assert (block["config"]["epochs"], block["config"]["lr"]) == (3, 0.001)
    assert block["inputs"] == {"data": "data.h5"}  # as an experiment names its inputs
    stage = tmp_path / "stage.yaml"
    stage.write_text("run: train-vision\ninputs: {data: c.h5}\nout: v.h5\nconfig: {epochs: 2}\n")
    block = _printed("train-vision", "--config", stage)
    assert (block["out"], block["inputs"]["data"], block["config"]["epochs"]) == ("v.h5",
                                                                                 "c.h5", 2)
    collect = tmp_path / "collect.yaml"
    collect.write_text("run: collect\nout: imgs.h5\nconfig: {n: 7, randomise: [objects]}\n")
    block = _printed("collect", "--config", collect)
    assert block["out"] == "imgs.h5" and block["config"]["n"] == 7
    assert block["config"]["randomise"] == ["objects"]


@pytest.mark.parametrize("text, expected", [
    ("scal: 0.3\n", "Did you mean: 'scale'?"),
    ("scale: abc\n", "key 'scale'"),
    ("run: collect\nconfig: {n: 3}\n", "a 'collect' stage"),
    ("scale: [1\n", "not valid YAML"),
])
def test_bad_files_are_one_line_naming_the_file_and_key(tmp_path: Path, text: str,
                                                        expected: str) -> None:
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    code, out, err = _run("convert", "images.h5", "--config", path, "--print-config")
    message = (out + err).strip()
    assert code == 1 and "bad.yaml" in message and expected in message
    assert len(message.splitlines()) == 1 and "Traceback" not in message


def test_a_missing_input_names_its_argument() -> None:
    code, out, err = _run("convert", "--print-config")
    assert code == 1 and "missing IMAGES" in out + err


def test_like_a_zoo_model_takes_its_camera_retina_and_scale() -> None:
    collect = _printed("collect", "--like", MODEL)
    assert (collect["config"]["width"], collect["config"]["height"]) == (320, 200)
    assert _printed("collect", "--like", MODEL, "--width", "640")["config"]["width"] == 640
    convert = _printed("convert", "images.h5", "--like", MODEL)
    assert convert["inputs"]["retina"] == str(MODEL) and convert["config"]["scale"] == 0.35
    downscale = _printed("convert", "images.h5", "--downscale", "--like", MODEL)
    assert downscale["config"]["size"] == [76, 42] and "retina" not in downscale["inputs"]
    agent = _printed("train-agent", "--state", "features", "--like", MODEL)
    assert agent["inputs"]["vision"] == str(MODEL)
    assert (agent["config"]["width"], agent["config"]["height"]) == (320, 200)
    assert "inputs" not in _printed("train-agent", "--like", MODEL)  # dynamics: no vision
    assert _printed("train-vision", "d.h5", "--like", MODEL)["config"]["arch"] == "resnet64"
    # --retina MODEL (the model carries its retina): its image size and scale unless given
    assert _printed("convert", "images.h5", "--retina", MODEL)["config"]["scale"] == 0.35
    collect = _printed("collect", "--retina", MODEL)["config"]
    assert (collect["width"], collect["height"], collect["scale"]) == (320, 200, 0.35)


def test_data_like_a_zoo_model_fits_it_and_a_mismatch_names_the_scale(tmp_path: Path) -> None:
    """The new user's path: collect and convert like the zoo model (--retina takes the model,
    which carries its retina), evaluate it; data at another scale is refused naming the scale
    that fits. Run as a log file sees it: plain progress lines, no bar."""
    images = tmp_path / "images.h5"
    done = subprocess.run([*COMMAND, "collect", "--n", "4", "--episode-length", "2", "--like",
                           str(MODEL), "--out", str(images)], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert "collect: 4/4 (100%)" in done.stderr and "━" not in done.stderr
    fits, other = tmp_path / "fits.h5", tmp_path / "other.h5"
    code, out, err = _run("convert", images, "--like", MODEL, "--out", fits)
    assert code == 0, out + err
    code, out, err = _run("convert", images, "--retina", MODEL, "--scale", "0.3", "--out", other)
    assert code == 0, out + err
    code, out, err = _run("evaluate", MODEL, "--data", fits, "--num-threads", "1")
    assert code == 0, out + err
    assert "mean_error_px" in out
    code, out, err = _run("evaluate", MODEL, "--data", other, "--num-threads", "1")
    assert code == 1 and "convert with --scale 0.35" in out + err
    assert f"--like {MODEL}" in out + err


def test_printed_stage_blocks_are_an_experiments_stages(tmp_path: Path) -> None:
    """What --print-config prints is an experiment stage as retinakit run reads it: stage
    blocks of every kind put together plan (dry run), and each reads back through --config."""
    agent = ROOT / "model_cards" / "ddpg_dynamics" / "ddpg_dynamics.h5"
    commands = {
        "images": ["collect", "--n", "10", "--like", MODEL, "--retina", MODEL],
        "cortical": ["convert", "images", "--like", MODEL],  # inputs: a stage, or a file
        "merged": ["merge", "cortical", "cortical", "--out", "m.h5"],
        "retina": ["retina", "build", "--like", MODEL],
        "vision": ["train-vision", "merged", "--epochs", "2"],
        "vision_eval": ["evaluate", MODEL, "--data", "cortical"],
        "agent": ["train-agent", "--state", "features", "--like", MODEL, "--steps", "300"],
        "agent_eval": ["evaluate", agent, "--episodes", "5"],
        "tracking": ["track", agent, "--steps", "20"],
        "exported": ["export", MODEL, "--format", "onnx"],
    }
    stages = {}
    for name, argv in commands.items():
        block = _printed(*argv)
        path = tmp_path / f"{name}.yaml"
        path.write_text(yaml.safe_dump(block))
        read_back = [argv[0], *(argv[1:2] if argv[0] == "retina" else []), "--config", path]
        assert _printed(*read_back) == block, name
        stages[name] = block
    experiment = tmp_path / "exp.yaml"
    experiment.write_text(yaml.safe_dump({"name": "printed", "out_dir": str(tmp_path / "runs"),
                                          "stages": stages}))
    code, out, err = _run("run", experiment, "--dry-run")
    assert code == 0, out + err
    assert all(name in out for name in stages)
