"""The retina's native CPU path (retina/fast.py, the C extension) against the torch path."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest
import scipy.sparse as sp
import torch
from typer.testing import CliRunner

from retinakit.errors import ConfigError
from retinakit.retina import Retina, SSNNConfig, fast, generate_ssnn
from retinakit.retina.retina import PATHS
from retinakit_cli.main import app
from tests.cli_entry import ROOT

W, H = 96, 80  # the lens overhangs every edge: clipped fields and nodes off the image

# Skipped where the optional extension is not built, but run (and fail) where the environment
# demands it (RETINAKIT_REQUIRE_NATIVE=1: CI, whose install must compile it).
native = pytest.mark.skipif(not fast.available() and not fast.required(),
                            reason=fast.unavailable_reason() or "built")
TOL = dict(rtol=1e-5, atol=2e-3)  # float32 sums in another order, values up to 255


@pytest.fixture(scope="module")
def points():
    return generate_ssnn(SSNNConfig(nodes=600, iterations=300, seed=1))


@pytest.fixture(scope="module")
def retina(points):
    return Retina.build(points, image_size=(W, H))


def frames(n, channels=3, seed=0, h=H, w=W):
    return np.random.default_rng(seed).integers(0, 256, (n, h, w, channels), dtype=np.uint8)


def both(retina, images, **kw):
    """(native, torch) of sample and to_cortical."""
    out = []
    for fn in (retina.sample, retina.to_cortical):
        out.append((fn(images, backend="native", **kw), fn(images, backend="torch", **kw)))
    return out


@native
@pytest.mark.parametrize("batch", [1, 2, 3, 4, 5, 8, 17])
def test_native_equals_torch_on_random_images(retina, batch):
    images = frames(batch, seed=batch)
    for new, old in both(retina, images):
        assert new.shape == old.shape and new.dtype == old.dtype == np.float32
        np.testing.assert_allclose(new, old, **TOL)
    assert np.abs(new).max() > 50  # real content, not zeros on both sides


@native
def test_native_frames_do_not_depend_on_their_batch(retina):
    # Frames run in groups of 4, 2, 1 with the same arithmetic: bit for bit the same values.
    images = frames(7, seed=12)
    for fn in (retina.sample, retina.to_cortical):
        batched = fn(images, backend="native")
        for i in range(len(images)):
            np.testing.assert_array_equal(batched[i], fn(images[i], backend="native"))


@native
@pytest.mark.parametrize("channels", [1, 2, 4])
def test_native_equals_torch_for_other_channel_counts(retina, channels):
    images = frames(5, channels, seed=channels)
    for new, old in both(retina, images):
        np.testing.assert_allclose(new, old, **TOL)


@native
@pytest.mark.parametrize("dtype", [np.float32, np.float64, np.float16])
def test_native_takes_float_images(retina, dtype):
    images = (frames(3, seed=7) / 255.0).astype(dtype)
    for new, old in both(retina, images):
        np.testing.assert_allclose(new, old, rtol=1e-5, atol=1e-5)


@native
@pytest.mark.parametrize("batch", [1, 2, 4, 17])
def test_vector_kernels_equal_portable_ones(retina, batch):
    t = torch.from_numpy(frames(batch, seed=11))
    kernels, cortex = retina._native_plan("kernels"), retina._native_plan("cortex")
    for plan in (None, cortex):
        vec = fast.run(kernels, t, retina.box, plan, simd=True)
        portable = fast.run(kernels, t, retina.box, plan, simd=False)
        np.testing.assert_allclose(vec, portable, **TOL)
    floats = t.float() / 255
    np.testing.assert_allclose(fast.run(kernels, floats, retina.box, cortex, simd=True),
                               fast.run(kernels, floats, retina.box, cortex, simd=False),
                               rtol=1e-5, atol=1e-6)


@native
def test_nodes_off_the_image_sample_zero(points):
    # Fixated near a corner: most of the lens is off the image.
    r = Retina.build(points, image_size=(W, H), fixation=(3.0, 4.5))
    assert (~r.visible).sum() > r.n_nodes // 2
    images = frames(3, seed=2)
    (s_new, s_old), (c_new, c_old) = both(r, images)
    assert np.all(s_new[:, ~r.visible] == 0)
    np.testing.assert_allclose(s_new, s_old, **TOL)
    np.testing.assert_allclose(c_new, c_old, **TOL)


@native
def test_lens_entirely_off_the_image(points):
    r = Retina.build(points, image_size=(W, H), fixation=(-500.0, -500.0))
    assert not r.visible.any()
    images = frames(2, seed=3)
    (s_new, s_old), (c_new, c_old) = both(r, images)
    assert np.all(s_new == 0) and np.all(s_old == 0)
    np.testing.assert_array_equal(c_new, c_old)


@native
def test_single_pixel_fields_and_a_single_bright_pixel(points):
    # Widths 1 and 2 (1x1 and 2x2 fields) among the usual ones, from a node table.
    table = Retina.build(points, image_size=(W, H)).table.copy()
    table[::3, 4] = 1
    table[1::7, 4] = 2
    r = Retina.build(table, image_size=(W, H))
    ones = np.flatnonzero((table[:, 4] == 1) & r.visible)
    assert len(ones) > 10
    assert np.all(np.diff(r.sampling_matrix.indptr)[ones] == 1)
    image = np.zeros((H, W, 3), np.uint8)
    image[H // 2, W // 3] = (255, 10, 1)
    (s_new, s_old), (c_new, c_old) = both(r, image)
    assert s_new.shape == (r.n_nodes, 3)  # a single image in, a single image out
    np.testing.assert_allclose(s_new, s_old, **TOL)
    np.testing.assert_allclose(c_new, c_old, **TOL)
    assert s_new[:, 0].max() > 0
    images = frames(4, seed=5)
    for new, old in both(r, images):
        np.testing.assert_allclose(new, old, **TOL)


@native
def test_every_field_width_from_1_to_40(points):
    # The vector kernels specialise by the vectors a row takes (widths <= 21) and loop over
    # blocks of 16 weights beyond.
    table = Retina.build(points, image_size=(W, H)).table.copy()
    table[:, 4] = np.arange(len(table)) % 40 + 1
    r = Retina.build(table, image_size=(W, H))
    assert set(np.diff(r.sampling_matrix.indptr)) >= {1, 4, 9, 16 * 16, 21 * 21, 40 * 40}
    for batch in (1, 2, 4):
        for new, old in both(r, frames(batch, seed=batch)):
            np.testing.assert_allclose(new, old, **TOL)
        floats = frames(batch, seed=batch).astype(np.float32)
        for new, old in both(r, floats):
            np.testing.assert_allclose(new, old, **TOL)


@native
def test_uint8_output_and_torch_in_torch_out(retina):
    images = frames(4, seed=9)
    new = retina.to_cortical(images, dtype=np.uint8, backend="native")
    old = retina.to_cortical(images, dtype=np.uint8, backend="torch")
    assert new.dtype == np.uint8 and new.shape == old.shape
    # rounding of the float32 sums can move a value at .5 by one level
    assert np.abs(new.astype(int) - old).max() <= 1
    assert (new != old).mean() < 1e-3
    t = torch.from_numpy(images)
    out = retina.to_cortical(t, backend="native")
    assert isinstance(out, torch.Tensor) and out.dtype == torch.float32
    np.testing.assert_array_equal(out.numpy(), retina.to_cortical(images, backend="native"))


@native
def test_strided_and_read_only_inputs(retina):
    images = frames(9, seed=4)
    every_other = torch.from_numpy(images)[::2]           # a stride between frames
    flipped = torch.from_numpy(images).flip(2)            # not row-major inside a frame
    read_only = images[:3].copy()
    read_only.flags.writeable = False
    for x in (every_other, flipped, read_only):
        for new, old in both(retina, x):
            np.testing.assert_allclose(new, old, **TOL)


@native
def test_cortical_scale_shares_the_kernels(retina):
    other = retina.with_cortical_scale(0.7)
    retina.sample(frames(1)[0])  # builds the kernel plan
    other = retina.with_cortical_scale(0.6)
    assert other._native_plan("kernels") is retina._native_plan("kernels")
    images = frames(2, seed=6)
    np.testing.assert_allclose(other.to_cortical(images, backend="native"),
                               other.to_cortical(images, backend="torch"), **TOL)


def test_auto_falls_back_to_torch_without_the_extension(retina, monkeypatch):
    images = frames(3, seed=8)
    expected = retina.to_cortical(images, backend="torch")
    monkeypatch.setattr(fast, "_native", None)
    assert not fast.available() and not fast.auto_enabled()
    np.testing.assert_array_equal(retina.to_cortical(images), expected)
    np.testing.assert_array_equal(retina.sample(images), retina.sample(images, backend="torch"))
    with pytest.raises(ConfigError, match="not built"):
        retina.to_cortical(images, backend="native")


def test_environment_turns_the_native_path_off(retina, monkeypatch):
    def refuse(*_args, **_kw):
        raise AssertionError("the native path ran")

    monkeypatch.setenv(fast.BACKEND_ENV, "torch")
    monkeypatch.setattr(fast, "run", refuse)
    retina.to_cortical(frames(1)[0])
    retina.sample(frames(1)[0])


def test_unknown_backend_refused(retina):
    with pytest.raises(ConfigError, match="backend"):
        retina.sample(frames(1)[0], backend="cuda")


@native
def test_fields_that_are_not_rectangles_stay_on_torch(retina):
    # Three weights in four dropped: rows are no longer dense, the plan declines them.
    m = retina.sampling_matrix.tocoo()
    keep = np.arange(m.nnz) % 4 == 0
    sparse = sp.csr_matrix((m.data[keep], (m.row[keep], m.col[keep])), shape=m.shape)
    x0, _, x1, _ = retina.box
    assert fast.kernel_plan(sparse, x1 - x0, retina._raster_order()) is None
    r = Retina(retina.table, retina.config, sparse, retina.box, retina.cortex)
    images = frames(2, seed=10)
    np.testing.assert_array_equal(r.to_cortical(images), r.to_cortical(images, backend="torch"))
    with pytest.raises(ConfigError, match="dense rectangles"):
        r.sample(images, backend="native")


@native
def test_plan_holds_the_matrix_exactly(retina):
    kp = retina._native_plan("kernels")
    order = retina._raster_order()
    x0, y0, x1, y1 = retina.box
    bw = x1 - x0
    # rebuild the CSR matrix from the rectangles: same entries, same weights, bit for bit
    rows, cols, vals = [], [], []
    for i in range(len(kp.kh)):
        kh, kw = int(kp.kh[i]), int(kp.kw[i])
        v, u = np.meshgrid(np.arange(kh) + kp.v0[i], np.arange(kw) + kp.u0[i], indexing="ij")
        rows.append(np.full(kh * kw, order[i]))
        cols.append((v * bw + u).ravel())
        vals.append(kp.weights[kp.woff[i] : kp.woff[i] + kh * kw])
    rebuilt = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                            shape=retina.sampling_matrix.shape)
    assert (rebuilt != retina.sampling_matrix).nnz == 0


def test_bench_retina_command_times_both_paths(tmp_path):
    out = tmp_path / "retina.json"
    res = CliRunner().invoke(app, ["bench", "retina", "--tessellation", "8k", "--width", "64",
                                   "--height", "40", "--repeats", "1", "--json", str(out)])
    assert res.exit_code == 0, res.output
    figures = json.loads(out.read_text())
    assert figures["bench"] == "retina" and figures["options"]["repeats"] == 1
    paths = ["torch", "native"] if fast.available() else ["torch"]
    one_thread = [r for r in figures["rows"] if r["device"] == "cpu" and r["threads"] == 1]
    assert [(r["batch"], r["path"]) for r in one_thread] == [(b, p) for b in (1, 8) for p in paths]
    assert all(r["to_cortical_ms"] > 0 and r["to_cortical_cpu_ms"] > 0 for r in one_thread)
    assert figures["reference_ms"] > 0 and figures["native"] == fast.isa()
    if fast.available():
        assert figures["native_speedup"]["8"] > 0
        assert "image->cortical, 1 thread, batch 8: native" in res.output


@native
def test_native_path_runs_subpixel_imports_as_retinavision_kernels():
    # `retina import`'s sub-pixel kernels (off-centre Gaussians in their patches) are dense
    # rectangles too: the native path takes them and computes RetinaVision's values.
    from retinakit.retina import retinavision_reference as rv
    from retinakit.retina.tessellation import load_tessellation

    loc, offsets = rv.generate(load_tessellation("8k")[::20])
    images = frames(3, seed=5, h=64, w=80)
    ref = rv.sample(images[1], loc, rv.kernels(loc, offsets), (32, 40))
    for centres in ("subpixel", "rounded"):
        retina = Retina.build(loc, (80, 64), (40, 32), centres=centres)
        assert retina.path(3) == ("native" if fast.isa() == "avx512" else "native-scalar")
        for new, old in both(retina, images):
            np.testing.assert_allclose(new, old, **TOL)
        on = ~np.isnan(ref[:, 0])
        got = retina.sample(images, backend="native")[1][on]
        if centres == "subpixel":
            np.testing.assert_allclose(got, ref[on], rtol=0, atol=2e-4)
        else:
            assert np.abs(got - ref[on]).max() > 10


def test_bench_retina_times_subpixel_and_rounded_imports_side_by_side(tmp_path):
    import pickle

    from retinakit.retina import retinavision_reference as rv
    from retinakit.retina.tessellation import load_tessellation

    table = tmp_path / "rv_loc.pkl"
    table.write_bytes(pickle.dumps(rv.generate(load_tessellation("8k")[::20])[0], protocol=2))
    out = tmp_path / "retina.json"
    res = CliRunner().invoke(app, ["bench", "retina", "--retinavision", str(table), "--width",
                                   "64", "--height", "40", "--repeats", "1", "--json", str(out)])
    assert res.exit_code == 0, res.output
    figures = json.loads(out.read_text())
    assert figures["centres"] == ["subpixel", "rounded"]
    assert figures["options"]["retinavision"] == str(table) and figures["nodes"] == 400
    paths = ["torch", "native"] if fast.available() else ["torch"]
    one_thread = [r for r in figures["rows"] if r["device"] == "cpu" and r["threads"] == 1]
    assert [(r["batch"], r["centres"], r["path"]) for r in one_thread] == [
        (b, c, p) for b in (1, 8) for c in ("subpixel", "rounded") for p in paths]
    assert all(r["to_cortical_ms"] > 0 for r in one_thread)
    assert "centres" in res.output and "rounded" in res.output


#: Where one value in 10^5 that rounds differently shows: 60 noise images of 160x100 through a
#: 2,000-node retina at scale 0.7 (793,800 uint8 values; the two paths differ in 1 here).
BIG_W, BIG_H, BIG_N, BIG_NODES = 160, 100, 60, 2000


@pytest.fixture(scope="module")
def big_retina():
    pts = generate_ssnn(SSNNConfig(nodes=BIG_NODES, iterations=100, seed=1))
    return Retina.build(pts, image_size=(BIG_W, BIG_H)).with_cortical_scale(0.7)


@native
def test_each_path_gives_the_same_bytes_however_it_runs_and_the_two_differ_by_a_level_at_most(
        big_retina):
    """The uint8 cortical images of one path do not depend on the batch split (the native
    kernels group frames by 4, 2, 1) nor on torch's thread count; native and torch round a
    value near .5 to neighbouring levels, which is why a multi-process stage makes every
    process take one path (tests/test_backends_ray.py, tests/test_convert.py)."""
    images = frames(BIG_N, seed=21, h=BIG_H, w=BIG_W)
    native_bytes = big_retina.to_cortical(images, dtype=np.uint8, backend="native")
    torch_bytes = big_retina.to_cortical(images, dtype=np.uint8, backend="torch")
    assert native_bytes.size > 5 * 10**5
    for split in (1, 3, 7):
        parts = [big_retina.to_cortical(images[i : i + split], dtype=np.uint8, backend="native")
                 for i in range(0, BIG_N, split)]
        np.testing.assert_array_equal(np.concatenate(parts), native_bytes)
    threads = torch.get_num_threads()
    try:
        for count in (1, 2):
            torch.set_num_threads(count)
            again = big_retina.to_cortical(images, dtype=np.uint8, backend="torch")
            np.testing.assert_array_equal(again, torch_bytes)
    finally:
        torch.set_num_threads(threads)
    assert np.abs(native_bytes.astype(int) - torch_bytes).max() <= 1
    assert (native_bytes != torch_bytes).sum() <= native_bytes.size // 10**4


def test_path_names_what_runs_here(retina, monkeypatch):
    assert retina.path(3, "torch") == "torch"
    assert retina.path(3, device="cuda") == "torch"  # the native kernels are CPU only
    if fast.auto_enabled():
        assert retina.path(3) == retina.path(1) == "native"
        assert retina.path(2) == "native-scalar"  # no vector kernels for 2 channels
    monkeypatch.setenv(fast.BACKEND_ENV, "torch")
    assert retina.path(3) == "torch"
    assert set(PATHS) == {"native", "native-scalar", "torch"}


def test_require_path_refuses_a_path_this_process_cannot_take(retina, monkeypatch):
    retina.require_path("torch")  # always there
    with pytest.raises(ConfigError, match="retina path: expected one of"):
        retina.require_path("fast")
    if fast.isa() == "avx512":
        retina.require_path("native")
        monkeypatch.setenv(fast.BACKEND_ENV, "torch")  # off for "auto" only: still takes it
        retina.require_path("native")
        with pytest.raises(ConfigError, match="it would run the native path"):
            retina.require_path("native-scalar")
    monkeypatch.setattr(fast, "_native", None)  # as a worker importing a copy without it
    with pytest.raises(ConfigError) as err:
        retina.require_path("native")
    text = str(err.value)
    assert "\n" not in text
    assert "the retina's native path was chosen" in text and "is not built" in text
    assert f"{fast.BACKEND_ENV}=torch" in text
    retina.require_path("torch")


@pytest.mark.skipif(not fast.required(), reason=f"{fast.REQUIRE_ENV} is not 1 here")
def test_the_extension_is_built_where_required():
    assert fast.available(), fast.unavailable_reason()


def test_a_failed_compile_fails_the_install_only_where_required(tmp_path):
    """setup.py with a compiler that fails: the build goes on without the extension (the torch
    path), but under RETINAKIT_REQUIRE_NATIVE=1 (CI) it fails."""
    (tmp_path / "retinakit" / "retina").mkdir(parents=True)
    shutil.copy(ROOT / "setup.py", tmp_path)
    shutil.copy(ROOT / "retinakit" / "retina" / "_fastretina.c", tmp_path / "retinakit" / "retina")
    assert f'REQUIRE_ENV = "{fast.REQUIRE_ENV}"' in (ROOT / "setup.py").read_text()
    env = {k: v for k, v in os.environ.items() if k != fast.REQUIRE_ENV}
    env["CC"] = "false"  # a compiler that fails every file
    codes = {}
    for required in ("", "1"):
        result = subprocess.run(
            [sys.executable, "setup.py", "-q", "build_ext", "--inplace"], cwd=tmp_path,
            capture_output=True, text=True, timeout=120, env={**env, fast.REQUIRE_ENV: required})
        codes[required] = result.returncode
        assert not list((tmp_path / "retinakit" / "retina").glob("_fastretina*.so"))
    assert codes[""] == 0 and codes["1"] != 0, codes


def test_native_demanded_by_the_environment_refuses_rather_than_take_torch(retina,
                                                                           monkeypatch):
    """RETINAKIT_RETINA_BACKEND=native, as a Ray worker of a driver on the native path is
    given: where the extension is missing, backend="auto" refuses in one line."""
    images = frames(2, seed=13)
    monkeypatch.setenv(fast.BACKEND_ENV, "native")
    if fast.isa() == "avx512":
        assert fast.auto_choice() == retina.path(3) == "native"
        np.testing.assert_array_equal(retina.to_cortical(images),
                                      retina.to_cortical(images, backend="native"))
    monkeypatch.setattr(fast, "_native", None)  # a worker importing a copy without it
    with pytest.raises(ConfigError) as err:
        retina.to_cortical(images)
    assert "\n" not in str(err.value)
    assert str(err.value).startswith(f"{fast.BACKEND_ENV}=native (the driver's retina path")
    assert "is not built" in str(err.value) and f"{fast.BACKEND_ENV}=torch" in str(err.value)
    retina.to_cortical(images, backend="torch")  # asked for by name: still runs
