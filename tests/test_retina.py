"""The retina: receptive fields, sampling, backprojection, cortical images, save/load."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from retinakit.artifacts import read_info
from retinakit.errors import ArtifactError, ConfigError
from retinakit.retina import (
    FieldRules,
    Retina,
    RetinaModule,
    SSNNConfig,
    generate_ssnn,
    sample_reference,
)
from retinakit.retina.receptive_fields import kernel_origin

W, H = 96, 80  # the lens (~111 px wide) overhangs every edge: edge renormalisation is exercised


@pytest.fixture(scope="module")
def points():
    return generate_ssnn(SSNNConfig(nodes=600, iterations=300, seed=1))


@pytest.fixture(scope="module")
def retina(points):
    return Retina.build(points, image_size=(W, H))


@pytest.fixture(scope="module")
def image():
    return np.random.default_rng(0).integers(0, 256, (H, W, 3), dtype=np.uint8)


def test_build_is_deterministic(points, retina):
    again = Retina.build(points, image_size=(W, H))
    assert (retina.sampling_matrix != again.sampling_matrix).nnz == 0
    assert (retina.cortex.matrix != again.cortex.matrix).nnz == 0
    assert retina.cortical_shape == again.cortical_shape


def test_receptive_field_rules(retina):
    t = retina.table
    central = np.argsort(np.hypot(t[:, 0], t[:, 1]))[:20]
    assert t[central, 2].min() == pytest.approx(1.0)
    np.testing.assert_allclose(t[:, 3], 0.5 * t[:, 2])
    np.testing.assert_array_equal(t[:, 4], np.maximum(3, np.ceil(2.4 * t[:, 2] - 1e-9)))


def test_sampling_equals_reference_loop(retina, image):
    ours = retina.sample(image)
    ref = sample_reference(image, retina.table, retina.fixation)
    assert ours.shape == (retina.n_nodes, 3) and ours.dtype == np.float32
    np.testing.assert_allclose(ours, ref, rtol=1e-5, atol=1e-3)


def test_reference_equality_off_centre_fixation(points, image):
    r = Retina.build(points, image_size=(W, H), fixation=(20.25, 61.7))
    np.testing.assert_allclose(
        r.sample(image), sample_reference(image, r.table, r.fixation), rtol=1e-5, atol=1e-3
    )


def test_kernels_sum_to_one(retina):
    sums = np.asarray(retina.sampling_matrix.sum(axis=1)).ravel()
    vis = retina.visible
    assert 0 < (~vis).sum() < retina.n_nodes // 5  # lens overhangs the corners of the image
    np.testing.assert_allclose(sums[vis], 1.0, atol=1e-5)
    assert np.all(sums[~vis] == 0)


def test_edge_renormalisation_is_exact(points, retina):
    # The same lens on a larger canvas (+100 px each side, same sub-pixel offsets) has every
    # kernel whole; the edge kernels of the small image must be those, cropped and rescaled.
    pad = 100
    big = Retina.build(points, image_size=(W + 2 * pad, H + 2 * pad),
                       fixation=(retina.fixation[0] + pad, retina.fixation[1] + pad))
    bx0, by0, bx1, _ = big.box
    sx0, sy0, sx1, _ = retina.box
    small = retina.sampling_matrix.tocsr()
    full = big.sampling_matrix.tocsr()
    clipped = 0
    for i in range(retina.n_nodes):
        if not retina.visible[i]:
            continue
        fr = full.getrow(i)
        v, u = np.divmod(fr.indices, bx1 - bx0)
        u, v = u + bx0 - pad, v + by0 - pad                     # small-image coordinates
        inside = (u >= 0) & (u < W) & (v >= 0) & (v < H)
        expected = fr.data[inside] / fr.data[inside].sum()
        sr = small.getrow(i)
        cols = (v[inside] - sy0) * (sx1 - sx0) + (u[inside] - sx0)
        order = np.argsort(cols)
        np.testing.assert_array_equal(sr.indices, cols[order])
        np.testing.assert_allclose(sr.data, expected[order], rtol=2e-6, atol=1e-7)
        clipped += int((~inside).any())
    assert clipped > 20  # the test really covered edge kernels


def test_constant_image_samples_and_backprojects_to_constant(retina):
    img = np.full((H, W, 3), 77, dtype=np.uint8)
    s = retina.sample(img)
    np.testing.assert_allclose(s[retina.visible], 77.0, rtol=1e-5)
    assert np.all(s[~retina.visible] == 0)
    back = retina.backproject(s)
    norm = np.asarray(retina.sampling_matrix.sum(axis=0)).ravel()
    x0, y0, x1, y1 = retina.box
    covered = np.zeros((H, W), bool)
    covered[y0:y1, x0:x1] = (norm > 0).reshape(y1 - y0, x1 - x0)
    assert covered.mean() > 0.8
    np.testing.assert_allclose(back[covered], 77.0, rtol=1e-5)
    assert np.all(back[~covered] == 0)


def test_single_bright_pixel_lands_on_covering_nodes(retina):
    u, v = 31, 52
    img = np.zeros((H, W, 1), dtype=np.float32)
    img[v, u, 0] = 1.0
    s = retina.sample(img)[:, 0]
    t = retina.table
    w = t[:, 4]
    u0 = kernel_origin(retina.fixation[0] + t[:, 0], w)
    v0 = kernel_origin(retina.fixation[1] + t[:, 1], w)
    covers = (u0 <= u) & (u < u0 + w) & (v0 <= v) & (v < v0 + w)
    assert covers.sum() >= 1
    np.testing.assert_array_equal(s > 0, covers)


def test_cortical_image_of_constant_is_constant(retina):
    img = np.full((2, H, W, 3), 200.0, dtype=np.float32)
    cort = retina.to_cortical(img)
    hc, wc = retina.cortical_shape
    assert cort.shape == (2, hc, wc, 3)
    cov = retina.cortex.coverage
    assert cov.mean() > 0.3
    np.testing.assert_allclose(cort[:, cov], 200.0, rtol=1e-5)
    assert np.all(cort[:, ~cov] == 0)


def test_cortex_halves_and_sizes(retina):
    hc, wc = retina.cortical_shape
    col = retina.cortex.nodes[:, 0]
    left = retina.cortex.hemifield == 0
    assert np.all(retina.table[left, 0] < 0) and np.all(retina.table[~left, 0] >= 0)
    assert col[left].max() < col[~left].min()  # halves side by side
    small = retina.with_cortical_scale(0.7)
    assert small.sampling_matrix is retina.sampling_matrix
    # The scale renders the cortex directly: every cortical length is 0.7 times as long
    # (positions from the margin, dist_5, sigma); kernel widths, margins and the image size
    # follow by the rounding rules of cortical_map.
    big, cut, s = retina.cortex, small.cortex, 0.7
    rules = retina.config.cortical_rules
    np.testing.assert_allclose(cut.nodes[:, 2:4], s * big.nodes[:, 2:4], rtol=1e-12)
    np.testing.assert_array_equal(
        cut.nodes[:, 4],
        np.maximum(rules.min_width, np.ceil(rules.width_factor * cut.nodes[:, 2] - 1e-9)))

    def margin(nodes):
        return np.ceil(nodes[:, 4].max() / 2.0) + 1

    def width_left(nodes, m):  # left columns run from m to m + (r range)
        return np.ceil((nodes[left, 0] - m).max() + 2 * m)

    mb, ms = margin(big.nodes), margin(cut.nodes)
    wb, wsm = width_left(big.nodes, mb), width_left(cut.nodes, ms)
    np.testing.assert_allclose(cut.nodes[:, 1] - ms, s * (big.nodes[:, 1] - mb), atol=1e-9)
    np.testing.assert_allclose(cut.nodes[left, 0] - ms, s * (big.nodes[left, 0] - mb),
                               atol=1e-9)
    np.testing.assert_allclose(cut.nodes[~left, 0] - wsm - ms,
                               s * (big.nodes[~left, 0] - wb - mb), atol=1e-9)
    assert wsm == np.ceil(s * (big.nodes[left, 0] - mb).max() + 2 * ms)
    expected = (np.ceil(s * (big.nodes[:, 1] - mb).max() + 2 * ms),
                wsm + np.ceil(s * (big.nodes[~left, 0] - wb - mb).max() + 2 * ms))
    assert small.cortical_shape == tuple(int(v) for v in expected)
    assert (hc, wc) == (int(np.ceil((big.nodes[:, 1] - mb).max() + 2 * mb)),
                        int(wb + np.ceil((big.nodes[~left, 0] - wb - mb).max() + 2 * mb)))


def test_fused_path_equals_sample_then_cortical(retina, image):
    batch = np.stack([image, image[::-1].copy()])
    fused = retina.to_cortical(batch)
    two_step = retina.cortical(retina.sample(batch))
    np.testing.assert_allclose(fused, two_step, rtol=1e-5, atol=1e-3)
    u8 = retina.to_cortical(batch, dtype=np.uint8)
    assert u8.dtype == np.uint8
    np.testing.assert_array_equal(u8, np.clip(np.round(fused), 0, 255).astype(np.uint8))


def test_batch_equals_single_and_uint8_equals_float(retina, image):
    batch = np.stack([image, 255 - image])
    s = retina.sample(batch)
    assert s.shape == (2, retina.n_nodes, 3)
    np.testing.assert_allclose(s[0], retina.sample(image), rtol=1e-6, atol=1e-4)
    np.testing.assert_allclose(s[1], retina.sample((255 - image).astype(np.float64)),
                               rtol=1e-6, atol=1e-4)


def test_large_batches_are_merged_in_chunks(retina, image):
    # OpenCV merges at most 128 channels at once: 64 RGB images take several merges.
    rng = np.random.default_rng(3)
    batch = rng.integers(0, 256, (64, H, W, 3), dtype=np.uint8)
    big = retina.to_cortical(batch)
    small = np.concatenate([retina.to_cortical(batch[i : i + 8]) for i in range(0, 64, 8)])
    np.testing.assert_allclose(big, small, rtol=1e-5, atol=1e-3)


def test_torch_in_torch_out(retina, image):
    t = torch.from_numpy(image).unsqueeze(0)
    out = retina.to_cortical(t)
    assert isinstance(out, torch.Tensor) and out.shape == (1, *retina.cortical_shape, 3)
    np.testing.assert_allclose(out.numpy()[0], retina.to_cortical(image), rtol=1e-6)


def test_module_channels_first(retina, image):
    module = RetinaModule(retina)
    out = module(torch.from_numpy(np.stack([image] * 3)))
    assert out.shape == (3, 3, *retina.cortical_shape)
    samples = RetinaModule(retina, output="samples")(torch.from_numpy(image[None]))
    assert samples.shape == (1, retina.n_nodes, 3)


@pytest.mark.skipif(not torch.cuda.is_available(), reason="CUDA not available")
def test_cuda_matches_cpu(points, image):
    r = Retina.build(points, image_size=(W, H))
    cpu = r.to_cortical(image)
    gpu = r.to("cuda").to_cortical(torch.from_numpy(image).cuda()).cpu().numpy()
    np.testing.assert_allclose(gpu, cpu, rtol=1e-4, atol=1e-2)


def test_save_load_round_trip(tmp_path, retina, image):
    path = retina.save(tmp_path / "retina.h5")
    info = read_info(path, "retina")
    assert info.attrs["image_width"] == W and info.attrs["nodes"] == retina.n_nodes
    back = Retina.load(path)
    np.testing.assert_array_equal(back.table, retina.table)
    assert (back.sampling_matrix != retina.sampling_matrix).nnz == 0
    assert (back.cortex.matrix != retina.cortex.matrix).nnz == 0
    assert back.box == retina.box and back.config == retina.config
    np.testing.assert_array_equal(back.to_cortical(image), retina.to_cortical(image))


def test_load_refuses_other_kinds(tmp_path):
    from retinakit.artifacts import ArtifactWriter

    with ArtifactWriter(tmp_path / "x.h5", "images", config={}):
        pass
    with pytest.raises(ArtifactError, match="expected a retinakit 'retina' artifact"):
        Retina.load(tmp_path / "x.h5")


@pytest.mark.parametrize(
    "bad,match",
    [
        (np.zeros((H, W, 3), np.int16), "expected dtype uint8 or float, found int16"),
        (np.zeros((H, W, 3), bool), "expected dtype uint8 or float, found bool"),
        (np.zeros((H + 1, W, 3), np.uint8), rf"expected shape \(B, {H}, {W}, C\)"),
        (np.zeros((2, H, W - 1, 3), np.uint8), "found \\(2, 80, 95, 3\\)"),
    ],
)
def test_bad_images_refused(retina, bad, match):
    with pytest.raises(ConfigError, match=match):
        retina.to_cortical(bad)


def test_bad_values_refused(retina):
    with pytest.raises(ConfigError, match=rf"expected shape \(B, {retina.n_nodes}, C\)"):
        retina.cortical(np.zeros((1, retina.n_nodes + 1, 3), np.float32))


def test_bad_tessellation_refused():
    with pytest.raises(ConfigError, match=r"found shape \(10, 3\)"):
        Retina.build(np.zeros((10, 3)), image_size=(32, 32))


def test_lens_width_rule(points):
    r = Retina.build(points, image_size=(W, H), rules=FieldRules(lens_width=60.0))
    assert 2 * np.hypot(r.table[:, 0], r.table[:, 1]).max() == pytest.approx(60.0)
    assert r.config.lens_width == 60.0
