"""Bad experiment files and options: one line naming the file and the key (with the valid
choices), exit 1, no traceback, nothing run."""

from __future__ import annotations

import textwrap

import pytest
from typer.testing import CliRunner

from retinakit_cli.main import app

runner = CliRunner()

GOOD = """
out_dir: {out}
stages:
  retina:
    run: retina-build
    config: {{nodes: 300, iterations: 60, width: 64, height: 40}}
  images:
    run: collect
    config: {{n: 6, width: 64, height: 40, renderer: tiny, episode_length: 3}}
  cortical:
    run: convert
    inputs: {{images: images, retina: retina}}
  vision:
    run: train-vision
    inputs: {{data: cortical}}
    config: {{epochs: 1}}
"""


def _run(tmp_path, text, *args):
    path = tmp_path / "exp.yaml"
    path.write_text(textwrap.dedent(text).format(out=tmp_path / "run"))
    res = runner.invoke(app, ["run", str(path), *args])
    return path, res


def _one_line(res, *fragments):
    assert res.exit_code == 1, res.output
    lines = [line for line in res.output.strip().splitlines() if line.strip()]
    assert len(lines) == 1, res.output
    assert "Traceback" not in res.output
    for fragment in fragments:
        assert fragment in lines[0], lines[0]
    return lines[0]


def _edit(old, new):
    assert old in GOOD
    return GOOD.replace(old, new)


CASES = {
    "unknown top key": (GOOD.replace("stages:", "stagse:"), (),
                        ("unknown key 'stagse'", "did you mean 'stages'")),
    "unknown config key": (_edit("{{epochs: 1}}", "{{epochz: 1}}"), (),
                           ("stages.vision.config", "epochz", "Did you mean", "epochs")),
    "wrong type": (_edit("{{epochs: 1}}", "{{epochs: many}}"), (),
                   ("stages.vision.config", "epochs", "many")),
    "missing input": (_edit("inputs: {{images: images, retina: retina}}",
                            "inputs: {{retina: retina}}"), (),
                      ("stages.cortical.inputs.images: missing",)),
    "unknown input stage": (_edit("{{data: cortical}}", "{{data: cortcal}}"), (),
                            ("stages.vision.inputs.data", "did you mean 'cortical'")),
    "missing input file": (_edit("{{data: cortical}}", "{{data: nowhere/c.h5}}"), (),
                           ("stages.vision.inputs.data", "no such file")),
    "unknown input slot": (_edit("{{data: cortical}}", "{{dta: cortical}}"), (),
                           ("stages.vision.inputs", "did you mean 'data'")),
    "unknown stage kind": (_edit("run: collect", "run: colect"), (),
                           ("stages.images.run", "did you mean 'collect'")),
    "cycle": (_edit("inputs: {{images: images, retina: retina}}",
                    "inputs: {{images: vision, retina: retina}}"), (),
              ("a cycle", "cortical -> vision -> cortical")),
    "path under config": (_edit("{{epochs: 1}}", "{{epochs: 1, data: x.h5}}"), (),
                          ("stages.vision.config.data", "inputs")),
    "bad -p": (GOOD, ("-p", "stages.vision.config.epochs"), ("expected key=value",)),
    "-p unknown stage": (GOOD, ("-p", "stages.vison.config.epochs=2"),
                         ("did you mean 'vision'",)),
    "-p wrong type": (GOOD, ("-p", "stages.vision.config.epochs=two"), ("epochs", "two")),
    "--only unknown": (GOOD, ("--only", "visoin"), ("--only", "did you mean 'vision'")),
    "not yaml": ("stages: [a\n", (), ("not valid YAML",)),
    "unknown grid axis": (_edit("run: train-vision", "run: train-vision\n    grid: [seed]"), (),
                          ("stages.vision.grid", "unknown grid axis 'seed'")),
}


@pytest.mark.parametrize("case", CASES, ids=list(CASES))
def test_bad_input_is_one_line_and_nothing_runs(tmp_path, case):
    text, args, fragments = CASES[case]
    path, res = _run(tmp_path, text, *args)
    line = _one_line(res, *fragments)
    assert str(path) in line  # names the file
    assert not (tmp_path / "run").exists()


def test_missing_experiment_file(tmp_path):
    res = runner.invoke(app, ["run", str(tmp_path / "none.yaml")])
    _one_line(res, "no such experiment file")


def test_the_good_file_plans(tmp_path):
    _, res = _run(tmp_path, GOOD, "--dry-run")
    assert res.exit_code == 0, res.output
    assert "run   vision  missing" in res.output.replace("    ", "  ")
