"""RetinaVision interop: the safe unpickler and imports of the reference files."""

from __future__ import annotations

import pickle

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
    np.testing.assert_array_equal(retina.table, table[:, [0, 1, 4, 5, 6]])
    assert retina.config.source == "retinavision:8k_loc.pkl"
    img = np.random.default_rng(1).integers(0, 256, (260, 300, 3), dtype=np.uint8)
    idx = np.linspace(0, len(table) - 1, 400).astype(int)
    ref = sample_reference(img, retina.table[idx], retina.fixation)
    np.testing.assert_allclose(retina.sample(img)[idx], ref, rtol=1e-5, atol=1e-3)


# --------------------------------------------------------------------------------------------
# `retina import` places the table as RetinaVision does
# --------------------------------------------------------------------------------------------


def retinavision_sample(image: np.ndarray, loc: np.ndarray, fix: tuple[int, int]) -> np.ndarray:
    """RetinaVision's ``Retina.sample`` (its CPU path, retinavision/retina.py), one node at a
    time: ``fix`` is its (row, column) fixation, cast to int; the image is NaN-padded by the
    lens width; each kernel's patch starts at ``int(Y - w/2 + 0.5)``, ``int(X - w/2 + 0.5)``;
    the kernel is its ``gausskernel`` (a Gaussian of the table's sigma centred on the patch,
    normalised to sum 1); pixels off the image (NaN) are masked out and the kernel renormalised
    by the weight left. Nodes entirely off the image give NaN, as there. Returns (N, 3)."""
    fix = (int(fix[0]), int(fix[1]))
    width = 2 * int(np.abs(loc[:, :2]).max() + loc[:, 6].max() / 2.0)
    p = width
    pic = np.full((image.shape[0] + 2 * p, image.shape[1] + 2 * p, 3), np.nan)
    pic[p:-p, p:-p] = image
    xs = loc[:, 0] + fix[1] + p
    ys = loc[:, 1] + fix[0] + p
    out = np.zeros((len(loc), 3))
    for i in range(len(loc)):
        w = loc[i, 6]
        y1, y2 = int(ys[i] - w / 2 + 0.5), int(ys[i] + w / 2 + 0.5)
        x1, x2 = int(xs[i] - w / 2 + 0.5), int(xs[i] + w / 2 + 0.5)
        extract = pic[y1:y2, x1:x2]
        k = int(w)
        shift = (k - 1) / 2.0
        grid = np.arange(k) - shift
        coeff = np.exp(-(grid[None, :] ** 2 + grid[:, None] ** 2) / (2 * loc[i, 5] ** 2))
        coeff /= coeff.sum()
        kernel = np.dstack((coeff, coeff, coeff))
        mask = np.where(np.isnan(extract), 0, 1.0)
        with np.errstate(divide="ignore", invalid="ignore"):
            f = 1.0 / np.sum(mask * kernel, axis=(0, 1))
            out[i] = np.sum(np.nan_to_num(extract) * kernel, axis=(0, 1)) * f
    return out


def retinavision_table(points: np.ndarray) -> np.ndarray:
    """A RetinaVision-format (N, 7) node table from unit-disk points, as its ``rf_ozimek``
    writes one: node centres rounded to the kernel grid (``xy_sumitha``: integers for odd
    widths, half-integers for even ones), then ``[x, y, ecc, angle, dist_5, sigma, width]``."""
    from retinakit.retina.receptive_fields import node_table

    ours = node_table(points)
    x, y, d5, sigma, width = ours.T
    odd = width % 2 == 1

    def snap(v: np.ndarray) -> np.ndarray:
        r = np.round(v)
        return np.where(odd, r, r + np.sign(v - r) * 0.5)

    cx, cy = snap(x), snap(y)
    return np.c_[cx, cy, np.hypot(x, y), np.arctan2(cy, cx), d5, sigma, width]


def _import_and_compare(table_file, tmp_path, size: tuple[int, int]) -> dict:
    """`retinakit retina import` of ``table_file`` for ``size`` (default fixation), and its
    samples of a textured image against RetinaVision's own sampling at (H // 2, W // 2)."""
    from typer.testing import CliRunner

    from retinakit_cli.main import app

    w, h = size
    out = tmp_path / "imported.h5"
    result = CliRunner().invoke(app, ["retina", "import", str(table_file), "--width", str(w),
                                      "--height", str(h), "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert f"fixation ({w // 2}, {h // 2}): RetinaVision's integer centre" in result.output
    retina = Retina.load(out)
    assert retina.fixation == (w // 2, h // 2)
    table = import_retinavision(table_file)
    image = np.random.default_rng(7).integers(0, 256, (h, w, 3), dtype=np.uint8)
    ref = retinavision_sample(image, table, (h / 2, w / 2))  # RetinaVision's own int() cast
    ours = retina.sample(image).astype(np.float64)
    on_image = ~np.isnan(ref[:, 0])
    # the same nodes see the image (the rest sample 0 here, NaN there) ...
    np.testing.assert_array_equal(retina.visible, on_image)
    assert np.all(ours[~on_image] == 0)
    # ... and every one of them samples the same value (float32 rounding of 0-255 sums)
    np.testing.assert_allclose(ours[on_image], ref[on_image], rtol=0, atol=2e-4)
    return {"retina": retina, "image": image, "ref": ref, "on_image": on_image}


def test_import_samples_as_retinavision_does(tmp_path):
    # A RetinaVision-format table made by its own rules from the shipped 8k tessellation
    # (runs everywhere); the reference tables themselves are checked below when present.
    from retinakit.retina import load_tessellation

    path = tmp_path / "8k_like_loc.pkl"
    path.write_bytes(pickle.dumps(retinavision_table(load_tessellation("8k")), protocol=2))
    got = _import_and_compare(path, tmp_path, (64, 40))
    assert got["on_image"].sum() > 500
    # The geometric centre (retina build's convention) is half a pixel off from it.
    centred = Retina.build(import_retinavision(path), image_size=(64, 40))
    assert centred.fixation == (31.5, 19.5)
    off = np.abs(centred.sample(got["image"])[got["on_image"]] - got["ref"][got["on_image"]])
    assert off.max() > 10


@pytest.mark.parametrize("name", ["8k_loc.pkl", "ret50k_loc.pkl"])
def test_import_of_reference_tables_samples_as_retinavision(shared_reference, tmp_path, name):
    got = _import_and_compare(shared_reference / name, tmp_path, (48, 30))
    assert got["on_image"].sum() > 400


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
