"""RetinaVision interop: the safe unpickler and imports of the reference files."""

from __future__ import annotations

import pickle
from pathlib import Path

import numpy as np
import pytest

from retinakit.errors import ArtifactError
from retinakit.retina import Retina, import_retinavision, load_array_pickle, sample_reference


class _Evil:
    def __reduce__(self):
        return (print, ("pwned",))


def test_array_pickle_round_trip(tmp_path):
    arr = np.arange(21, dtype=np.float64).reshape(3, 7)
    path = tmp_path / "table.pkl"
    path.write_bytes(pickle.dumps(arr, protocol=2))
    np.testing.assert_array_equal(load_array_pickle(path), arr)
    np.testing.assert_array_equal(import_retinavision(path), arr)


@pytest.mark.parametrize(
    "obj,match",
    [
        (_Evil(), r"refused to unpickle '(__builtin__|builtins)\.print'"),
        ({"a": 1}, "expected a numpy array in the pickle, found dict"),
        (np.array([object()], dtype=object), "refused to unpickle"),
    ],
)
def test_pickles_other_than_arrays_are_refused(tmp_path, obj, match, capsys):
    path = tmp_path / "bad.pkl"
    path.write_bytes(pickle.dumps(obj, protocol=2))
    with pytest.raises(ArtifactError, match=match):
        load_array_pickle(path)
    assert "pwned" not in capsys.readouterr().out


def test_wrong_table_shape_and_garbage_refused(tmp_path):
    path = tmp_path / "t.pkl"
    path.write_bytes(pickle.dumps(np.zeros((4, 3))))
    with pytest.raises(ArtifactError, match=r"shape \(N, 7\), found \(4, 3\)"):
        import_retinavision(path)
    path.write_bytes(b"not a pickle at all")
    with pytest.raises(ArtifactError, match="not a readable pickle"):
        import_retinavision(path)
    with pytest.raises(ArtifactError, match="unknown RetinaVision file type"):
        import_retinavision(tmp_path / "x.txt")


def test_import_reference_node_tables(shared_reference):
    t50 = import_retinavision(shared_reference / "ret50k_loc.pkl")
    t8 = import_retinavision(shared_reference / "8k_loc.pkl")
    assert t50.shape == (50000, 7) and t8.shape == (8192, 7)
    assert np.all(np.diff(t50[:, 2]) >= 0)  # sorted by eccentricity
    tess = import_retinavision(shared_reference / "50k_tessellation.mat")
    assert tess.shape == (50000, 2) and np.hypot(*tess.T).max() <= 1.0
    cort = load_array_pickle(shared_reference / "8k_cort_leftloc.pkl")
    assert cort.ndim == 2 and cort.shape[1] == 7


def test_our_rules_reproduce_retinavision_dist5(shared_reference):
    # Our scaling of their 50k tessellation gives their node table's dist_5 and sigma.
    tess = import_retinavision(shared_reference / "50k_tessellation.mat")
    table = import_retinavision(shared_reference / "ret50k_loc.pkl")
    from retinakit.retina.receptive_fields import node_table

    ours = node_table(tess)
    np.testing.assert_allclose(ours[:100, 2], table[:100, 4], rtol=1e-6)
    np.testing.assert_allclose(ours[:100, 3], table[:100, 5], rtol=1e-6)


def test_retina_from_imported_table_samples_by_that_table(shared_reference):
    table = import_retinavision(shared_reference / "8k_loc.pkl")
    retina = Retina.build(shared_reference / "8k_loc.pkl", image_size=(300, 260))
    # sigma, width as the table gives them; centres at the true positions (ecc, angle)
    np.testing.assert_array_equal(retina.table[:, 2:], table[:, 4:])
    true = table[:, 2:3] * np.c_[np.cos(table[:, 3]), np.sin(table[:, 3])]
    np.testing.assert_allclose(retina.table[:, :2], true, rtol=0, atol=1e-8)
    assert np.abs(retina.table[:, :2] - table[:, :2]).max() <= 0.5
    assert retina.config.source == "retinavision:8k_loc.pkl"
    assert retina.config.centres == "subpixel"
    img = np.random.default_rng(1).integers(0, 256, (260, 300, 3), dtype=np.uint8)
    idx = np.linspace(0, len(table) - 1, 400).astype(int)
    ref = sample_reference(img, retina.table[idx], retina.fixation)
    np.testing.assert_allclose(retina.sample(img)[idx], ref, rtol=1e-5, atol=1e-3)
    rounded = Retina.build(shared_reference / "8k_loc.pkl", (300, 260), centres="rounded")
    np.testing.assert_array_equal(rounded.table, table[:, [0, 1, 4, 5, 6]])


# --------------------------------------------------------------------------------------------
# `retina import` samples as RetinaVision does: its kernels (retinavision_reference, written
# from its published algorithm) at its fixation
# --------------------------------------------------------------------------------------------


def _rv_table(tmp_path, points: np.ndarray) -> tuple[Path, np.ndarray, np.ndarray]:
    """RetinaVision's node table of ``points`` as its generator makes it, pickled."""
    from retinakit.retina import retinavision_reference as rv

    loc, offsets = rv.generate(points)
    path = tmp_path / "rv_loc.pkl"
    path.write_bytes(pickle.dumps(loc, protocol=2))
    return path, loc, offsets


def _import(table_file, tmp_path, size: tuple[int, int], *extra: str) -> Retina:
    from typer.testing import CliRunner

    from retinakit_cli.main import app

    w, h = size
    out = tmp_path / f"imported{'_'.join(extra)}.h5"
    result = CliRunner().invoke(app, ["retina", "import", str(table_file), "--width", str(w),
                                      "--height", str(h), "--out", str(out), *extra])
    assert result.exit_code == 0, result.output
    assert f"fixation ({w // 2}, {h // 2}): RetinaVision's integer centre" in result.output
    retina = Retina.load(out)
    assert retina.fixation == (w // 2, h // 2)
    assert f"{retina.config.centres} centres" in result.output
    return retina


def _agrees(retina: Retina, image: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """Every node that sees the image samples RetinaVision's value (float32 rounding of 0-255
    sums), on both paths; the rest sample 0 here, NaN there. Returns the mask of the first."""
    on_image = ~np.isnan(ref[:, 0])
    np.testing.assert_array_equal(retina.visible, on_image)
    for backend in ("auto", "torch"):
        ours = retina.sample(image, backend=backend).astype(np.float64)
        assert np.all(ours[~on_image] == 0)
        np.testing.assert_allclose(ours[on_image], ref[on_image], rtol=0, atol=2e-4)
    return on_image


def test_import_samples_with_retinavision_kernels(tmp_path):
    # 400 nodes spread over the shipped 8k tessellation (kernels 3-23 px, odd and even) and an
    # 80 x 64 image the lens overhangs (clipped kernels, nodes wholly off the image).
    from retinakit.retina import load_tessellation
    from retinakit.retina import retinavision_reference as rv

    path, loc, offsets = _rv_table(tmp_path, load_tessellation("8k")[::20])
    assert len(loc) == 400 and {3, 4, 23} <= set(loc[:, 6].astype(int))
    w, h = 80, 64
    image = np.random.default_rng(7).integers(0, 256, (h, w, 3), dtype=np.uint8)
    fix = (h / 2, w / 2)  # RetinaVision's (row, column), cast to int there

    # default: each Gaussian at the node's true position, as RetinaVision's own kernels
    retina = _import(path, tmp_path, (w, h))
    assert retina.config.centres == "subpixel"
    from retinakit.artifacts import read_info

    assert read_info(tmp_path / "imported.h5", "retina").config["centres"] == "subpixel"
    from tests.test_artifact_schema import check

    check(tmp_path / "imported.h5")  # its `centres` attribute is in the retina's schema
    ref = rv.sample(image, loc, rv.kernels(loc, offsets), fix)
    on_image = _agrees(retina, image, ref)
    assert 100 < on_image.sum() < len(loc)

    # --centres rounded: the Gaussians at the table's rounded x, y (RetinaVision's sampling
    # with kernels of zero offset), exactly the import before #58 ...
    rounded = _import(path, tmp_path, (w, h), "--centres", "rounded")
    assert rounded.config.centres == "rounded"
    ref_rounded = rv.sample(image, loc, rv.kernels(loc, 0 * offsets), fix)
    _agrees(rounded, image, ref_rounded)
    old = Retina.build(loc[:, [0, 1, 4, 5, 6]], (w, h), (w // 2, h // 2))
    assert (old.sampling_matrix != rounded.sampling_matrix).nnz == 0
    assert old.box == rounded.box
    # ... which is many grey levels off RetinaVision's kernels on noise
    assert np.abs(ref_rounded - ref)[on_image].max() > 10

    # The geometric centre (retina build's convention) is half a pixel off from it.
    centred = Retina.build(loc, image_size=(w, h))
    assert centred.fixation == (39.5, 31.5)
    off = np.abs(centred.sample(image)[on_image] - ref[on_image])
    assert off.max() > 10


def test_import_of_a_tessellation_places_kernels_as_its_node_table(tmp_path):
    # RetinaVision's 50k_tessellation.mat and the table it generates from it give one retina:
    # the .mat's scaled points are the true positions; --centres rounded rounds them as the
    # table does.
    import scipy.io

    from retinakit.retina import load_tessellation

    points = load_tessellation("8k")[::20]
    path, loc, _ = _rv_table(tmp_path, points)
    mat = tmp_path / "tess.mat"
    scipy.io.savemat(mat, {"sorted": points})
    for centres in ("subpixel", "rounded"):
        a = Retina.build(path, (80, 64), (40, 32), centres=centres)
        b = Retina.build(import_retinavision(mat), (80, 64), (40, 32), centres=centres)
        assert a.config.centres == b.config.centres == centres
        np.testing.assert_allclose(a.table, b.table, rtol=0, atol=1e-9)
        assert a.box == b.box
        np.testing.assert_array_equal(a.sampling_matrix.indices, b.sampling_matrix.indices)
        np.testing.assert_allclose(a.sampling_matrix.data, b.sampling_matrix.data, atol=1e-7)
    np.testing.assert_array_equal(
        Retina.build(mat, (80, 64), (40, 32), centres="rounded").table[:, :2], loc[:, :2])


def test_tables_without_subpixel_columns_name_the_rounded_option(tmp_path):
    from typer.testing import CliRunner

    from retinakit.errors import ConfigError
    from retinakit.retina import load_tessellation
    from retinakit_cli.main import app

    path, loc, _ = _rv_table(tmp_path, load_tessellation("8k")[::20])
    bare = loc.copy()
    bare[:, 2:4] = 0  # a table without ecc/angle (RetinaVision's older rf_sumitha writes zeros)
    path.write_bytes(pickle.dumps(bare, protocol=2))
    args = ["retina", "import", str(path), "--width", "80", "--height", "64",
            "--out", str(tmp_path / "r.h5")]
    result = CliRunner().invoke(app, args)
    assert result.exit_code == 1
    assert "ecc/angle columns do not give sub-pixel centres" in result.output
    assert "--centres rounded" in result.output and "Traceback" not in result.output
    result = CliRunner().invoke(app, [*args, "--centres", "rounded"])
    assert result.exit_code == 0, result.output
    result = CliRunner().invoke(app, [*args, "--centres", "nearest", "--force"])
    assert result.exit_code == 1 and "expected one of subpixel, rounded" in result.output
    with pytest.raises(ConfigError, match="only for RetinaVision"):
        Retina.build(loc[:, [0, 1, 4, 5, 6]], (80, 64), centres="rounded")


def test_reference_generator_reproduces_retinavision_50k_table(shared_reference):
    # Our rewrite of RetinaVision's generator, run on its 50k tessellation, gives its shipped
    # node table: the same rounded x, y and widths, and ecc/angle/dist_5/sigma to 1e-12.
    from retinakit.retina import retinavision_reference as rv

    table = import_retinavision(shared_reference / "ret50k_loc.pkl")
    loc, offsets = rv.generate(import_retinavision(shared_reference / "50k_tessellation.mat"))
    np.testing.assert_array_equal(loc[:, [0, 1, 6]], table[:, [0, 1, 6]])
    np.testing.assert_allclose(loc, table, rtol=0, atol=1e-12)
    np.testing.assert_allclose(rv.offsets_from_table(table), offsets, rtol=0, atol=1e-12)


@pytest.mark.parametrize("name", ["8k_loc.pkl", "ret50k_loc.pkl"])
def test_import_of_reference_tables_samples_as_retinavision(shared_reference, tmp_path, name):
    # The shipped tables, with the kernels RetinaVision generates for them (the sub-pixel
    # offsets their ecc/angle columns hold), on the nodes a 48 x 30 image shows.
    from retinakit.retina import retinavision_reference as rv

    w, h = 48, 30
    table = import_retinavision(shared_reference / name)
    retina = _import(shared_reference / name, tmp_path, (w, h))
    near = np.flatnonzero(np.abs(table[:, :2]).max(axis=1) < 40)
    image = np.random.default_rng(7).integers(0, 256, (h, w, 3), dtype=np.uint8)
    ref = np.full((len(table), 3), np.nan)
    got = rv.sample(image, table, rv.kernels(table, rv.offsets_from_table(table), near),
                    (h / 2, w / 2))
    ref[near] = got[near]
    assert retina.visible[near].sum() > 400 and not retina.visible[~near].any()
    on = ~np.isnan(ref[:, 0])
    np.testing.assert_array_equal(retina.visible, on)
    np.testing.assert_allclose(retina.sample(image)[on], ref[on], rtol=0, atol=2e-4)


def test_fixation_conventions_are_shown(tmp_path):
    from retinakit.inspection import describe
    from retinakit.retina.retina import fixation_rule

    assert fixation_rule((639.5, 399.5), (1280, 800)).startswith("the geometric centre")
    assert fixation_rule((640, 400), (1280, 800)).startswith("RetinaVision's integer centre")
    assert fixation_rule((31, 21), (63, 43)).startswith("the image centre (odd size")
    assert fixation_rule((10, 3), (64, 40)).startswith("given")
    from retinakit.retina import load_tessellation

    built = Retina.build(load_tessellation("8k"), image_size=(64, 40))
    path = built.save(tmp_path / "built.h5")
    attrs = describe(path)["attributes"]
    assert (attrs["fixation_x"], attrs["fixation_y"]) == (31.5, 19.5)
    assert attrs["fixation_rule"] == "the geometric centre ((W - 1) / 2, (H - 1) / 2)"
    assert built.fixation_text == "(31.5, 19.5): the geometric centre ((W - 1) / 2, (H - 1) / 2)"


def test_rounding_to_the_kernel_grid_is_retinavisions():
    from retinakit.retina import retinavision_reference as rv
    from retinakit.retina.interop import round_to_kernel_grid

    v = np.array([0.5, -0.5, 1.5, -2.5, 0.2, -0.7, 3.49, 2.51, 7.0])
    for width in (3, 4, 5, 16):
        want = [rv.grid_centre(x, width) for x in v]
        np.testing.assert_array_equal(round_to_kernel_grid(v, np.full(len(v), width)), want)
