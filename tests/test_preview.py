"""`retinakit scene`: the picture of a configuration's scenes."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
from typer.testing import CliRunner

from retinakit.retina import Retina, SSNNConfig, generate_ssnn
from retinakit.sim import HandEyeConfig
from retinakit.sim.preview import GAP, preview_scenes
from retinakit_cli.main import app

runner = CliRunner()


def test_grid_of_marked_views_and_their_cortical_images(tmp_path: Path) -> None:
    cfg = HandEyeConfig(width=64, height=40, renderer="tiny", randomise=("colours", "table"))
    plain = preview_scenes(cfg, range(3), columns=2)
    assert plain.shape == (2 * 40 + GAP, 2 * 64 + GAP, 3) and plain.dtype == np.uint8
    assert np.all(plain[40:40 + GAP] == 255)  # the gap between the rows
    np.testing.assert_array_equal(preview_scenes(cfg, range(3), columns=2), plain)
    retina = Retina.build(generate_ssnn(SSNNConfig(nodes=300, iterations=100, seed=1)),
                          image_size=(64, 40))
    hc, wc = retina.cortical_shape
    tall = preview_scenes(cfg, [0], retina)
    assert tall.shape == (40 + round(64 * hc / wc), 64, 3)


def test_cli_writes_the_png_and_refuses_bad_scenes(tmp_path: Path) -> None:
    out = tmp_path / "scenes.png"
    res = runner.invoke(app, ["scene", "--object", "mesh-objects", "--table", "test", "--n", "2",
                              "--width", "64", "--height", "40", "--out", str(out)])
    assert res.exit_code == 0, res.output
    assert cv2.imread(str(out)).shape == (40, 2 * 64 + GAP, 3)
    res = runner.invoke(app, ["scene", "--object", "kettle", "--out", str(out)])
    assert res.exit_code == 1 and "object 'kettle': no such file" in res.output
