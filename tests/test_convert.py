"""retinakit convert: images -> cortical artifacts (retina, downscale, crop), resume, refusals."""

from __future__ import annotations

import json

import numpy as np
import pytest

from retinakit.artifacts import (
    ArtifactWriter,
    append_rows,
    create_rows,
    open_artifact,
    partial_path_for,
    read_info,
)
from retinakit.data.convert import ConvertConfig, convert
from retinakit.errors import ConfigError
from retinakit.inspection import describe
from retinakit.retina import Retina, SSNNConfig, fast, generate_ssnn
from tests.killing import assert_one_warning_at_most, run_and_kill

W, H, N = 72, 56, 11


def write_images(path, n=N, width=W, height=H, seed=0):
    """A small images artifact in the layout of CONTRIBUTING.md (as `retinakit collect`)."""
    rng = np.random.default_rng(seed)
    with ArtifactWriter(path, "images", config={"n": n}, seed=seed) as w:
        f = w.file
        imgs = create_rows(f, "images", (height, width, 3), "uint8")
        append_rows(imgs, rng.integers(0, 256, (n, height, width, 3), dtype=np.uint8))
        labels = f.create_group("labels")
        for name, shape, dtype in (("target_uv", (2,), "float32"), ("ee_xy", (2,), "float32"),
                                   ("object_xyz", (3,), "float32"), ("episode", (), "int32"),
                                   ("step", (), "int32")):
            ds = create_rows(labels, name, shape, dtype)
            append_rows(ds, rng.normal(size=(n, *shape)).astype(dtype) if dtype == "float32"
                        else np.arange(n, dtype=dtype))
        cam = f.create_group("camera")
        cam.attrs["fov"] = 60.0
        f.attrs.update({"renderer": "tiny", "width": width, "height": height, "rows_done": n})
    return path


@pytest.fixture(scope="module")
def retina_file(tmp_path_factory):
    pts = generate_ssnn(SSNNConfig(nodes=400, iterations=200, seed=2))
    path = tmp_path_factory.mktemp("r") / "retina.h5"
    Retina.build(pts, image_size=(W, H)).save(path)
    return path


@pytest.fixture
def images_file(tmp_path):
    return write_images(tmp_path / "images.h5")


def test_convert_round_trip(tmp_path, images_file, retina_file):
    out = convert(ConvertConfig(images=str(images_file), retina=str(retina_file),
                                out=str(tmp_path / "c.h5"), scale=0.7, batch_size=4),
                  show_progress=False)
    retina = Retina.load(retina_file).with_cortical_scale(0.7)
    hc, wc = retina.cortical_shape
    info = read_info(out, "cortical")
    assert info.attrs["transform"] == "retina" and info.attrs["rows_done"] == N
    assert (info.attrs["image_width"], info.attrs["image_height"]) == (W, H)
    assert [p["kind"] for p in info.parents] == ["images", "retina"]
    assert info.parents[0]["id"] == read_info(images_file).id
    with open_artifact(out, "cortical") as f, open_artifact(images_file, "images") as src:
        cort = f["cortical"][()]
        assert cort.shape == (N, hc, wc, 3) and cort.dtype == np.uint8
        np.testing.assert_array_equal(cort, retina.to_cortical(src["images"][()], dtype=np.uint8))
        for name in src["labels"]:
            np.testing.assert_array_equal(f["labels"][name][()], src["labels"][name][()])
        assert f["camera"].attrs["fov"] == 60.0
        assert f.attrs["renderer"] == "tiny"
    described = describe(out)
    assert described["kind"] == "cortical"
    assert json.loads(json.dumps(described, default=str))["attributes"]["transform"] == "retina"


def test_resume_equals_uninterrupted(tmp_path, images_file, retina_file):
    cfg = ConvertConfig(images=str(images_file), retina=str(retina_file),
                        out=str(tmp_path / "a.h5"), batch_size=3)
    full = convert(cfg, show_progress=False)

    part_cfg = ConvertConfig(**{**cfg.__dict__, "out": str(tmp_path / "b.h5")})

    def stop(rows):
        if rows >= 6:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        convert(part_cfg, show_progress=False, on_batch=stop)
    partial = tmp_path / "b.h5.partial"
    assert partial.exists() and not (tmp_path / "b.h5").exists()
    with __import__("h5py").File(partial, "r") as f:
        assert f.attrs["rows_done"] == 6
    resumed = convert(part_cfg, resume=True, show_progress=False)
    with open_artifact(full, "cortical") as a, open_artifact(resumed, "cortical") as b:
        np.testing.assert_array_equal(a["cortical"][()], b["cortical"][()])
        for name in a["labels"]:
            np.testing.assert_array_equal(a["labels"][name][()], b["labels"][name][()])
        assert b.attrs["rows_done"] == N


def _stop_after(rows_wanted):
    def stop(rows):
        if rows >= rows_wanted:
            raise KeyboardInterrupt

    return stop


def test_the_retina_path_is_recorded_and_a_resume_takes_the_files(
        tmp_path, images_file, retina_file, monkeypatch):
    """The rows of a file started on the torch path (RETINAKIT_RETINA_BACKEND=torch) are
    finished on it by a resume whose process would take the native one: one path per file."""
    cfg = ConvertConfig(images=str(images_file), retina=str(retina_file),
                        out=str(tmp_path / "auto.h5"), batch_size=3)
    retina = Retina.load(retina_file).with_cortical_scale(cfg.scale)
    here = retina.path(3)
    assert read_info(convert(cfg, show_progress=False)).attrs["retina_path"] == here
    part_cfg = ConvertConfig(**{**cfg.__dict__, "out": str(tmp_path / "torch.h5")})
    monkeypatch.setenv(fast.BACKEND_ENV, "torch")
    with pytest.raises(KeyboardInterrupt):
        convert(part_cfg, show_progress=False, on_batch=_stop_after(3))
    monkeypatch.delenv(fast.BACKEND_ENV)
    out = convert(part_cfg, resume=True, show_progress=False)
    assert read_info(out).attrs["retina_path"] == "torch"
    with open_artifact(out, "cortical") as f, open_artifact(images_file, "images") as src:
        np.testing.assert_array_equal(
            f["cortical"][()],
            retina.to_cortical(src["images"][()], dtype=np.uint8, backend="torch"))
    assert describe(out)["attributes"]["retina_path"] == "torch"


@pytest.mark.skipif(not fast.auto_enabled(), reason="the native path is not taken here")
def test_a_resume_that_cannot_take_the_files_path_is_refused(tmp_path, images_file,
                                                             retina_file, monkeypatch):
    cfg = ConvertConfig(images=str(images_file), retina=str(retina_file),
                        out=str(tmp_path / "c.h5"), batch_size=3)
    with pytest.raises(KeyboardInterrupt):
        convert(cfg, show_progress=False, on_batch=_stop_after(3))
    monkeypatch.setattr(fast, "_native", None)  # resumed where the extension is not built
    with pytest.raises(ConfigError, match=r"the retina's native path was chosen .*is not built"):
        convert(cfg, resume=True, show_progress=False)
    with __import__("h5py").File(partial_path_for(tmp_path / "c.h5"), "r") as f:
        assert f.attrs["rows_done"] == 3 and f.attrs["retina_path"] == "native"


_CHILD = """
import json, sys, time
from retinakit.data.convert import ConvertConfig, convert
convert(ConvertConfig(**json.loads(sys.argv[1])), resume=True, show_progress=False,
        on_batch=lambda rows: (print("rows_done", rows, flush=True), time.sleep(60)))
"""


@pytest.mark.integration  # killed and resumed in a subprocess: make test-integration
@pytest.mark.parametrize("moment", ["early", "late"])
def test_sigkill_then_resume_equals_uninterrupted(tmp_path, images_file, retina_file, moment,
                                                  capsys):
    cfg = ConvertConfig(images=str(images_file), retina=str(retina_file),
                        out=str(tmp_path / "a.h5"), batch_size=1)
    full = convert(cfg, show_progress=False)
    killed = tmp_path / "killed.h5"
    part_cfg = ConvertConfig(**{**cfg.__dict__, "out": str(killed)})
    run_and_kill(_CHILD, [json.dumps(part_cfg.__dict__)], killed, moment)
    if moment == "late":  # killed after its first batch of one image was checkpointed
        with __import__("h5py").File(partial_path_for(killed), "r") as f:
            assert f.attrs["rows_done"] == 1
            partial_id = f.attrs["id"]
    capsys.readouterr()
    convert(part_cfg, resume=True, show_progress=False)
    err = capsys.readouterr().err
    if moment == "late":  # resumed, not started again: the row kept, the same file finished
        assert "cannot be resumed" not in err, err
        assert read_info(killed).id == partial_id
    else:  # killed while the layout was made: it may have to start again (one warning)
        assert_one_warning_at_most(err)
    with open_artifact(full, "cortical") as a, open_artifact(killed, "cortical") as b:
        for name in ("cortical", *(f"labels/{k}" for k in a["labels"])):
            np.testing.assert_array_equal(a[name][()], b[name][()], err_msg=name)
        # the configs differ by "out" only; software (the git commit) may differ on resume
        skip = ("id", "created_utc", "config", "software")

        def attrs(f):
            return {k: v for k, v in f.attrs.items() if k not in skip}

        assert attrs(a).keys() == attrs(b).keys()
        for key in attrs(a):
            np.testing.assert_array_equal(a.attrs[key], b.attrs[key], err_msg=key)
        assert {**json.loads(a.attrs["config"]), "out": None} == \
            {**json.loads(b.attrs["config"]), "out": None}


def test_size_mismatch_refused(tmp_path, retina_file):
    other = write_images(tmp_path / "big.h5", n=2, width=W + 8, height=H)
    with pytest.raises(ConfigError, match=rf"retina built for {W}x{H} images, but .* holds "
                                          rf"{W + 8}x{H} images"):
        convert(ConvertConfig(images=str(other), retina=str(retina_file),
                              out=str(tmp_path / "c.h5")), show_progress=False)
    assert not (tmp_path / "c.h5").exists()


def test_downscale_baseline_like_cortical(tmp_path, images_file, retina_file):
    import cv2

    cort = convert(ConvertConfig(images=str(images_file), retina=str(retina_file),
                                 out=str(tmp_path / "c.h5")), show_progress=False)
    down = convert(ConvertConfig(images=str(images_file), out=str(tmp_path / "d.h5"),
                                 transform="downscale", like=str(cort)), show_progress=False)
    info = read_info(down, "cortical")
    assert info.attrs["transform"] == "downscale"
    assert [p["kind"] for p in info.parents] == ["images"]
    with open_artifact(down) as f, open_artifact(cort) as c, open_artifact(images_file) as src:
        assert f["cortical"].shape == c["cortical"].shape
        hc, wc = c["cortical"].shape[1:3]
        img = src["images"][4]
        np.testing.assert_array_equal(f["cortical"][4],
                                      cv2.resize(img, (wc, hc), interpolation=cv2.INTER_AREA))
    sized = convert(ConvertConfig(images=str(images_file), out=str(tmp_path / "e.h5"),
                                  transform="downscale", size=(20, 10)), show_progress=False)
    with open_artifact(sized) as f:
        assert f["cortical"].shape == (N, 10, 20, 3)


def test_centre_crop_front_end_same_budget_as_cortical(tmp_path, images_file, retina_file):
    """convert --crop --like CORTICAL: the frame's centre window at full resolution, pixel
    for pixel, with the cortical image's shape (the same pixel budget); too large a window is
    refused in one line."""
    from retinakit.data.convert import plain_frames
    from retinakit.vision.data import CorticalData

    cort = convert(ConvertConfig(images=str(images_file), retina=str(retina_file),
                                 out=str(tmp_path / "c.h5")), show_progress=False)
    crop = convert(ConvertConfig(images=str(images_file), out=str(tmp_path / "k.h5"),
                                 transform="crop", like=str(cort)), show_progress=False)
    with open_artifact(crop) as f, open_artifact(cort) as c, open_artifact(images_file) as src:
        assert f.attrs["transform"] == "crop"
        assert f["cortical"].shape == c["cortical"].shape  # the same pixel budget
        hc, wc = c["cortical"].shape[1:3]
        assert hc * wc < H * W
        y0, x0 = (H - hc) // 2, (W - wc) // 2
        np.testing.assert_array_equal(f["cortical"][3], src["images"][3][y0:y0 + hc, x0:x0 + wc])
    with CorticalData(str(crop)) as data:  # a training reads it as any cortical artifact
        assert data.meta.transform == "crop"
    frames = np.arange(2 * 6 * 8 * 3, dtype=np.uint8).reshape(2, 6, 8, 3)
    np.testing.assert_array_equal(plain_frames(frames, "crop", (4, 2)), frames[:, 2:4, 2:6])
    with pytest.raises(ConfigError, match="does not fit"):
        convert(ConvertConfig(images=str(images_file), out=str(tmp_path / "x.h5"),
                              transform="crop", size=(W + 2, H)), show_progress=False)


def test_bad_options_refused(tmp_path, images_file, retina_file):
    with pytest.raises(ConfigError, match="needs --retina"):
        convert(ConvertConfig(images=str(images_file), out=str(tmp_path / "x.h5")),
                show_progress=False)
    with pytest.raises(ConfigError, match="--size WxH or --like"):
        convert(ConvertConfig(images=str(images_file), out=str(tmp_path / "x.h5"),
                              transform="downscale"), show_progress=False)
    with pytest.raises(ConfigError, match="would overwrite the input"):
        convert(ConvertConfig(images=str(images_file), out=str(images_file),
                              retina=str(retina_file)), show_progress=False)


def test_cli_retina_build_show_and_convert(tmp_path):
    import cv2
    from typer.testing import CliRunner

    from retinakit_cli.main import app

    runner = CliRunner()
    retina = tmp_path / "r.h5"
    res = runner.invoke(app, ["retina", "build", "--nodes", "300", "--iterations", "60",
                              "--width", str(W), "--height", str(H), "--out", str(retina)])
    assert res.exit_code == 0, res.output
    assert "300 nodes" in res.output
    info = read_info(retina, "retina")
    assert info.attrs["source"] == "ssnn:nodes=300,seed=0,iterations=60"
    img = tmp_path / "img.png"
    cv2.imwrite(str(img), np.random.default_rng(0).integers(0, 256, (H, W, 3), dtype=np.uint8))
    res = runner.invoke(app, ["retina", "show", str(retina), "--image", str(img),
                              "--out", str(tmp_path / "fig.png")])
    assert res.exit_code == 0, res.output
    assert cv2.imread(str(tmp_path / "fig.png")) is not None
    images = write_images(tmp_path / "images.h5", n=3)
    res = runner.invoke(app, ["convert", str(images), "--retina", str(retina),
                              "--out", str(tmp_path / "c.h5")])
    assert res.exit_code == 0, res.output
    res = runner.invoke(app, ["convert", str(images), "--downscale", "--like",
                              str(tmp_path / "c.h5"), "--out", str(tmp_path / "d.h5")])
    assert res.exit_code == 0, res.output
    other = write_images(tmp_path / "other.h5", n=2, width=W * 2, height=H)
    res = runner.invoke(app, ["convert", str(other), "--retina", str(retina),
                              "--out", str(tmp_path / "x.h5")])
    assert res.exit_code == 1
    assert "retina built for" in res.output and "Traceback" not in res.output


def test_collect_with_retina_equals_collect_then_convert(tmp_path):
    """`collect --retina` (the CorticalSink) writes what collect followed by convert writes."""
    from retinakit.data.collect import CollectConfig, camera_description, collect
    from retinakit.data.convert import CorticalSink

    cw, ch = 64, 40
    pts = generate_ssnn(SSNNConfig(nodes=300, iterations=100, seed=5))
    retina = Retina.build(pts, image_size=(cw, ch)).save(tmp_path / "r.h5")
    cfg = CollectConfig(n=5, seed=3, width=cw, height=ch, renderer="tiny", episode_length=3)
    images = collect(cfg, tmp_path / "images.h5", progress=False)
    two_step = convert(ConvertConfig(images=str(images), retina=str(retina),
                                     out=str(tmp_path / "a.h5"), batch_size=2),
                       show_progress=False)
    sink = CorticalSink(cfg, camera_description(cfg), retina, 0.7)
    direct = collect(cfg, tmp_path / "b.h5", sink=sink, progress=False)
    info = read_info(direct, "cortical")
    assert [p["kind"] for p in info.parents] == ["retina"]
    assert info.config["retina"] == str(retina) and info.config["scale"] == 0.7
    with open_artifact(direct, "cortical") as b:
        assert "images" not in b
    _assert_same_cortical(two_step, direct)
    # --resume of the finished file does nothing (its config holds the sink's part too)
    again = CorticalSink(cfg, camera_description(cfg), retina, 0.7)
    assert collect(cfg, direct, resume=True, sink=again, progress=False) == direct
    assert read_info(direct).id == info.id


def _assert_same_cortical(a_path, b_path):
    """The same rows, labels, camera and layout attributes in two cortical artifacts."""
    with open_artifact(a_path, "cortical") as a, open_artifact(b_path, "cortical") as b:
        np.testing.assert_array_equal(a["cortical"][()], b["cortical"][()])
        assert sorted(a["labels"]) == sorted(b["labels"])
        for name in a["labels"]:
            np.testing.assert_array_equal(a["labels"][name][()], b["labels"][name][()])
        np.testing.assert_array_equal(a["camera"]["view_matrix"][()],
                                      b["camera"]["view_matrix"][()])
        for key in ("transform", "rows_done", "image_width", "image_height", "cortical_height",
                    "cortical_width", "cortical_scale", "renderer"):
            assert a.attrs[key] == b.attrs[key], key


def test_collect_with_retina_also_downscale_equals_collect_then_both_converts(tmp_path):
    """`collect --retina --also-downscale`: both outputs are what collect + convert (retina)
    and convert --downscale --like give; interrupted after a block, --resume finishes both
    the same."""
    from retinakit.data.collect import CollectConfig, camera_description, collect
    from retinakit.data.convert import CorticalSink

    cw, ch = 64, 40
    pts = generate_ssnn(SSNNConfig(nodes=300, iterations=100, seed=5))
    retina = Retina.build(pts, image_size=(cw, ch)).save(tmp_path / "r.h5")
    cfg = CollectConfig(n=7, seed=4, width=cw, height=ch, renderer="tiny", episode_length=3)
    images = collect(cfg, tmp_path / "images.h5", progress=False)
    cortical = convert(ConvertConfig(images=str(images), retina=str(retina), scale=0.5,
                                     out=str(tmp_path / "a.h5")), show_progress=False)
    downscaled = convert(ConvertConfig(images=str(images), transform="downscale",
                                       like=str(cortical), out=str(tmp_path / "a_down.h5")),
                         show_progress=False)

    def sink() -> CorticalSink:
        return CorticalSink(cfg, camera_description(cfg), retina, 0.5,
                            also_downscale=tmp_path / "b_down.h5")

    class Stop(Exception):
        pass

    def stop(done: int) -> None:
        raise Stop(done)

    with pytest.raises(Stop):
        collect(cfg, tmp_path / "b.h5", sink=sink(), on_block=stop, progress=False)
    assert partial_path_for(tmp_path / "b_down.h5").exists()
    direct = collect(cfg, tmp_path / "b.h5", resume=True, sink=sink(), progress=False)
    _assert_same_cortical(cortical, direct)
    _assert_same_cortical(downscaled, tmp_path / "b_down.h5")
    info = read_info(tmp_path / "b_down.h5", "cortical")
    assert info.complete and info.config["transform"] == "downscale"
    with open_artifact(downscaled, "cortical") as f:
        hc, wc = f["cortical"].shape[1:3]
    assert info.config["size"] == [wc, hc]
    assert read_info(direct).config["also_downscale"] == str(tmp_path / "b_down.h5")


def test_collect_with_retina_of_wrong_size_refused(tmp_path, retina_file):
    from retinakit.data.collect import CollectConfig, camera_description
    from retinakit.data.convert import CorticalSink

    cfg = CollectConfig(n=2, width=W + 2, height=H, renderer="tiny")
    with pytest.raises(ConfigError, match=rf"retina built for {W}x{H} images"):
        CorticalSink(cfg, camera_description(cfg), retina_file)


def test_cli_collect_with_retina(tmp_path):
    from typer.testing import CliRunner

    from retinakit_cli.main import app

    pts = generate_ssnn(SSNNConfig(nodes=300, iterations=100, seed=5))
    retina = Retina.build(pts, image_size=(64, 40)).save(tmp_path / "r.h5")
    res = CliRunner().invoke(app, ["collect", "--n", "3", "--width", "64", "--height", "40",
                                   "--renderer", "tiny", "--episode-length", "3",
                                   "--retina", str(retina), "--out", str(tmp_path / "c.h5")])
    assert res.exit_code == 0, res.output
    assert "3 cortical images" in res.output
    with open_artifact(tmp_path / "c.h5", "cortical") as f:
        assert f["cortical"].shape[0] == 3 and f.attrs["transform"] == "retina"
    res = CliRunner().invoke(app, ["collect", "--n", "3", "--width", "80", "--height", "40",
                                   "--renderer", "tiny", "--retina", str(retina),
                                   "--out", str(tmp_path / "x.h5")])
    assert res.exit_code == 1 and "retina built for 64x40 images" in res.output
    res = CliRunner().invoke(app, ["collect", "--n", "3", "--width", "64", "--height", "40",
                                   "--renderer", "tiny", "--episode-length", "3",
                                   "--retina", str(retina), "--also-downscale",
                                   "--out", str(tmp_path / "d.h5")])
    assert res.exit_code == 0, res.output
    assert f"wrote {tmp_path / 'd_downscale.h5'} (3 downscaled images" in res.output
    with open_artifact(tmp_path / "d_downscale.h5", "cortical") as f:
        assert f["cortical"].shape[0] == 3 and f.attrs["transform"] == "downscale"
    res = CliRunner().invoke(app, ["collect", "--n", "3", "--also-downscale",
                                   "--out", str(tmp_path / "y.h5")])
    assert res.exit_code == 1 and "--also-downscale needs --retina" in res.output
