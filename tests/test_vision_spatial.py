"""The spatial soft-argmax head (``..._spatial`` networks) and where cortical pixels look
(``vision/positions.py``): the positions a retina gives, the head's arithmetic, its weights on
disk, fine-tuning it from a pooled model and learning blobs with it."""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
import pytest
import torch

from retinakit.vision import load, train_vision
from retinakit.vision.models import ARCHITECTURES, build_model, count_parameters
from retinakit.vision.positions import pixel_positions, retina_positions
from retinakit.vision.store import read_weights
from tests.test_vision_train import TINY_CAMERA, tiny_config, write_blob_cortical

torch.set_num_threads(1)
SIZE = (16, 24)


@pytest.fixture(scope="module")
def tiny_retina():
    from retinakit.retina import Retina, SSNNConfig, generate_ssnn

    points = generate_ssnn(SSNNConfig(nodes=400, iterations=300, seed=0))
    return Retina.build(points, image_size=TINY_CAMERA, seed=0)


@pytest.fixture(scope="module")
def blobs(tmp_path_factory) -> Path:
    """Blue blobs at known (u, v) on resized ("downscale") images: their pixels' positions are
    their centres, so a spatial network can train on them without a retina."""
    folder = tmp_path_factory.mktemp("spatial")
    return write_blob_cortical(folder / "blobs.h5", n=96, size=SIZE, transform="downscale")


def pixel_grid(height: int, width: int) -> np.ndarray:
    u, v = pixel_positions(height, width)
    return np.stack([u, v, np.ones_like(u)])


def test_pixel_positions_follow_the_camera_convention():
    u, v = pixel_positions(2, 4)
    np.testing.assert_allclose(u[0], [-0.75, -0.25, 0.25, 0.75])
    np.testing.assert_allclose(v[:, 0], [-0.5, 0.5])


def test_retina_positions_say_where_each_cortical_pixel_looks(tiny_retina):
    pos = retina_positions(tiny_retina)
    hc, wc = tiny_retina.cortical_shape
    assert pos.shape == (3, hc, wc) and set(np.unique(pos[2])) == {0.0, 1.0}
    ones = np.ones((1, TINY_CAMERA[1], TINY_CAMERA[0], 1), np.float32)
    np.testing.assert_array_equal(pos[2] > 0, np.asarray(tiny_retina.to_cortical(ones))[0, ..., 0]
                                  > 0.5)
    # the left hemifield looks left, the right one right
    covered = pos[2] > 0
    assert pos[0][:, : wc // 2][covered[:, : wc // 2]].mean() < -0.1
    assert pos[0][:, wc // 2:][covered[:, wc // 2:]].mean() > 0.1
    # a small bright square: the cortex's brightness-weighted mean position is the square's
    width, height = TINY_CAMERA
    for col, row in ((30, 20), (60, 40), (48, 32)):
        image = np.zeros((1, height, width, 1), np.float32)
        image[0, row - 2:row + 2, col - 2:col + 2] = 1
        cortex = np.asarray(tiny_retina.to_cortical(image))[0, ..., 0]
        weight = cortex / cortex.sum()
        u, v = (weight * pos[0]).sum(), (weight * pos[1]).sum()
        assert u == pytest.approx(col / (width / 2) - 1, abs=0.08)
        assert v == pytest.approx(row / (height / 2) - 1, abs=0.08)


def test_the_head_reads_the_position_of_its_strongest_cell():
    torch.manual_seed(0)
    model = build_model("resnet128_spatial").eval()
    model.set_positions(pixel_grid(8, 12))
    assert model.spatial and not model.coord and not hasattr(model, "fc")
    fmap = torch.zeros(1, model.feature_dim, 4, 6)
    fmap[0, 0, 1, 4] = 1.0
    model.feature_map = lambda x: fmap  # the head's arithmetic alone
    with torch.no_grad():
        model.score.weight.zero_()
        model.score.weight[0, 0] = 50.0
        uv = model(torch.zeros(1, 3, 8, 12))[0]
        # the conv3 cell (1, 4) sits over cortical pixel (2, 8)
        np.testing.assert_allclose(uv.numpy(), pixel_grid(8, 12)[:2, 2, 8], atol=1e-4)
        assert model.heatmap(torch.zeros(1, 3, 8, 12)).sum().item() == pytest.approx(1.0)
        # a cell no node covers is never chosen
        grid = pixel_grid(8, 12)
        grid[2, 2, 8] = 0
        model.set_positions(grid)
        assert model.heatmap(torch.zeros(1, 3, 8, 12))[0, 1, 4].item() < 1e-6
    fresh = build_model("resnet64_coord_spatial")
    with pytest.raises(ValueError, match="set_positions was never called"):
        fresh(torch.zeros(1, 3, 8, 12))
    fresh.set_positions(pixel_grid(8, 12))
    with pytest.raises(ValueError, match="expects cortical images of 8x12"):
        fresh(torch.zeros(1, 3, 10, 12))
    # a fresh head scores every cell alike: the mean position
    with torch.no_grad():
        np.testing.assert_allclose(fresh.eval()(torch.zeros(1, 3, 8, 12))[0].numpy(),
                                   pixel_grid(8, 12)[:2, ::2, ::2].mean((1, 2)), atol=1e-6)


def test_every_base_comes_with_each_head():
    for base in ("resnet64", "resnet128"):
        for name in (base, f"{base}_coord"):
            assert f"{name}_spatial" in ARCHITECTURES and f"{name}_spatial_offset" in ARCHITECTURES
            pooled, spatial = build_model(name), build_model(f"{name}_spatial")
            # the fc layer (2 x features + 2) gives way to a 1x1 score (features + 1)
            assert count_parameters(pooled) - count_parameters(spatial) == pooled.feature_dim + 1
            # votes: a 1x1 convolution to two offsets (2 x features + 2)
            votes = build_model(f"{name}_spatial_offset")
            assert count_parameters(votes) - count_parameters(spatial) == 2 * pooled.feature_dim + 2
    with pytest.raises(ValueError, match="no spatial head"):
        build_model("resnet64").set_positions(pixel_grid(4, 4))


def test_positions_travel_with_the_weights():
    model = build_model("resnet64_spatial")
    model.set_positions(pixel_grid(6, 10))
    again = build_model("resnet64_spatial")
    again.load_state_dict(model.state_dict())
    torch.testing.assert_close(again.positions, model.positions)
    x = torch.randint(0, 256, (2, 3, 6, 10)).float()
    torch.testing.assert_close(again.eval()(x), model.eval()(x))


def test_a_spatial_network_learns_where_blobs_are(blobs, tmp_path):
    result = train_vision(tiny_config(blobs, tmp_path / "s.h5", arch="resnet128_spatial",
                                      epochs=8, lr=0.02), show_progress=False)
    with h5py.File(result.path, "r") as fh:
        test_index = fh["split/test_index"][:]
        positions = read_weights(fh["weights"])["positions"]
    with h5py.File(blobs, "r") as fh:
        targets = fh["labels/target_uv"][:]
        cortical = fh["cortical"][:]
    np.testing.assert_allclose(positions.numpy(), pixel_grid(*SIZE))
    baseline = np.mean((targets[test_index] - targets.mean(0)) ** 2)  # always the mean
    assert result.best_val_loss < 0.5 * baseline
    model = load(result.path)
    pred = model.predict_cortical(cortical[test_index])
    assert np.mean((pred - targets[test_index]) ** 2) == pytest.approx(result.best_val_loss,
                                                                       rel=0.05)
    maps = model.heatmap_cortical(cortical[:3])
    assert maps.shape == (3, SIZE[0] // 2, SIZE[1] // 2)
    np.testing.assert_allclose(maps.sum((1, 2)), 1, atol=1e-5)
    # features+uv: the pooled features, then the soft-argmax's (u, v), then (x, y)
    from retinakit.agent.states import vision_states

    camera = np.random.default_rng(0).integers(0, 256, (3, 100, 160, 3), dtype=np.uint8)
    states = vision_states(model, camera, np.zeros((3, 2)), with_uv=True)
    np.testing.assert_allclose(states[:, :-4], model.features_images(camera), atol=1e-6)
    np.testing.assert_allclose(states[:, -4:-2], model.predict_images(camera), atol=1e-6)


def test_fine_tuning_a_pooled_model_keeps_its_convolutions(blobs, tmp_path):
    pooled = train_vision(tiny_config(blobs, tmp_path / "p.h5", arch="resnet128", epochs=1),
                          show_progress=False).path
    # lr ~ 0, no momentum or decay: the starting convolutions come out (batch norm aside)
    cfg = tiny_config(blobs, tmp_path / "ps.h5", arch="resnet128_spatial", epochs=1, lr=1e-12,
                      momentum=0.0, weight_decay=0.0, init_from=str(pooled))
    out = train_vision(cfg, show_progress=False).path
    with h5py.File(pooled, "r") as fa, h5py.File(out, "r") as fb:
        before, after = read_weights(fa["weights"]), read_weights(fb["weights"])
    convs = [k for k in before if k.endswith("weight") and before[k].ndim == 4]
    assert len(convs) >= 5
    for key in convs:
        torch.testing.assert_close(after[key], before[key], atol=1e-6, rtol=0)
    from retinakit.errors import ConfigError

    assert "fc.weight" not in after and "score.weight" in after and "positions" in after
    with pytest.raises(ConfigError, match="has no spatial head"):
        load(pooled).heatmap_cortical(np.zeros((1, *SIZE, 3), np.uint8))
    from retinakit.errors import ConfigError

    with pytest.raises(ConfigError, match="is a resnet128, not a resnet64_spatial"):
        train_vision(tiny_config(blobs, tmp_path / "bad.h5", arch="resnet64_spatial",
                                 init_from=str(pooled)), show_progress=False)


def test_a_spatial_network_traces_and_exports_to_onnx(tmp_path):
    import onnxruntime as ort

    torch.manual_seed(0)
    model = build_model("resnet64_coord_spatial")
    model.set_positions(pixel_grid(42, 76))
    torch.nn.init.normal_(model.score.weight)  # a head that prefers some cells
    model.eval()
    x, other = (torch.randint(0, 256, (2, 3, 42, 76)).float() for _ in range(2))
    with torch.no_grad():
        traced = torch.jit.trace(model, x)
        np.testing.assert_allclose(traced(other).numpy(), model(other).numpy(), atol=1e-6)
        path = tmp_path / "spatial.onnx"
        torch.onnx.export(model, (x,), str(path), input_names=["input"], dynamo=False,
                          opset_version=17)
        expected = model(other).numpy()
    session = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    np.testing.assert_allclose(session.run(None, {"input": other.numpy()})[0], expected,
                               atol=1e-4)


def test_offset_votes_move_the_answer_by_the_expected_vote():
    from retinakit.vision.models import OFFSET_RANGE

    torch.manual_seed(0)
    plain, votes = build_model("resnet128_spatial"), build_model("resnet128_spatial_offset")
    assert votes.votes and not plain.votes
    plain.set_positions(pixel_grid(8, 12))
    torch.nn.init.normal_(plain.score.weight)
    missing, unexpected = votes.load_state_dict(plain.state_dict(), strict=False)
    assert set(missing) == {"offset.weight", "offset.bias"} and not unexpected
    plain.eval(), votes.eval()
    x = torch.randint(0, 256, (3, 3, 8, 12)).float()
    with torch.no_grad():
        torch.testing.assert_close(votes(x), plain(x))  # zero votes: the plain soft-argmax
        # every cell votes +half the range in u and -a quarter in v: the answer moves so
        votes.offset.bias.copy_(torch.atanh(torch.tensor([0.5, -0.25])))
        torch.testing.assert_close(votes(x) - plain(x),
                                   torch.tensor([[0.5, -0.25]]).expand(3, 2) * OFFSET_RANGE)


def test_votes_fine_tune_from_a_spatial_model_keeping_its_scores(blobs, tmp_path):
    spatial = train_vision(tiny_config(blobs, tmp_path / "s.h5", arch="resnet128_spatial",
                                       epochs=1), show_progress=False).path
    cfg = tiny_config(blobs, tmp_path / "so.h5", arch="resnet128_spatial_offset", epochs=1,
                      lr=1e-12, momentum=0.0, weight_decay=0.0, init_from=str(spatial))
    out = train_vision(cfg, show_progress=False).path
    with h5py.File(spatial, "r") as fa, h5py.File(out, "r") as fb:
        before, after = read_weights(fa["weights"]), read_weights(fb["weights"])
    for key in ("score.weight", "conv1.weight", "conv3.conv2.weight"):
        torch.testing.assert_close(after[key], before[key], atol=1e-6, rtol=0)
    assert after["offset.weight"].abs().max() < 1e-6


def test_context_scores_start_as_the_votes_head_and_see_the_whole_image():
    from retinakit.vision.models import CONTEXT_HIDDEN

    torch.manual_seed(0)
    votes = build_model("resnet128_spatial_offset")
    context = build_model("resnet128_spatial_offset_context")
    assert context.context and context.votes and not votes.context
    # an MLP of (cell, pooled) features: 2 x features -> hidden -> 1
    width = votes.feature_dim
    assert (count_parameters(context) - count_parameters(votes)
            == 2 * width * CONTEXT_HIDDEN + CONTEXT_HIDDEN + CONTEXT_HIDDEN + 1)
    votes.set_positions(pixel_grid(8, 12))
    torch.nn.init.normal_(votes.score.weight)
    missing, unexpected = context.load_state_dict(votes.state_dict(), strict=False)
    assert {k.split(".")[0] for k in missing} == {"context_hidden", "context_score"}
    assert not unexpected
    votes.eval(), context.eval()
    x = torch.randint(0, 256, (2, 3, 8, 12)).float()
    with torch.no_grad():
        torch.testing.assert_close(context(x), votes(x))  # zero last layer: the votes head
        # scores that weigh the cells by what the whole image holds: the maps differ
        torch.nn.init.normal_(context.context_score.weight)
        maps = context.heatmap(x)
        assert not torch.allclose(maps, votes.heatmap(x), atol=1e-4)
        # the context term of a cell depends on the other cells: change the image far from a
        # cell (beyond its receptive field), and that cell's context score changes too
        wide = torch.randint(0, 256, (2, 3, 8, 32)).float()
        other = wide.clone()
        other[:, :, :, 16:] = 255 - other[:, :, :, 16:]
        fmap, fother = context.feature_map(wide), context.feature_map(other)
        assert torch.allclose(fmap[:, :, 0, 0], fother[:, :, 0, 0])  # same cell features
        assert not torch.allclose(context.context_scores(fmap)[:, 0, 0, 0],
                                  context.context_scores(fother)[:, 0, 0, 0])


def test_a_context_head_fine_tunes_from_a_votes_model_and_exports(blobs, tmp_path):
    import onnxruntime as ort

    votes = train_vision(tiny_config(blobs, tmp_path / "v.h5", arch="resnet64_spatial_offset",
                                     epochs=1), show_progress=False).path
    cfg = tiny_config(blobs, tmp_path / "c.h5", arch="resnet64_spatial_offset_context",
                      epochs=1, init_from=str(votes))
    out = train_vision(cfg, show_progress=False).path
    with h5py.File(votes, "r") as fa, h5py.File(out, "r") as fb:
        assert fb.attrs["architecture"] == "resnet64_spatial_offset_context"
        after = read_weights(fb["weights"])
        assert read_weights(fa["weights"]).keys() < after.keys()
    model = load(out).net.eval()
    x = torch.randint(0, 256, (2, 3, *SIZE)).float()
    path = tmp_path / "context.onnx"
    with torch.no_grad():
        torch.onnx.export(model, (x,), str(path), input_names=["input"], dynamo=False,
                          opset_version=17)
        expected = model(x).numpy()
    session = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    np.testing.assert_allclose(session.run(None, {"input": x.numpy()})[0], expected, atol=1e-4)
