"""Tests of retinakit.vision.models: the paper's ResNet64 and ResNet128."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from retinakit.vision import (
    ARCHITECTURES,
    CorticalResNet,
    ResNet64,
    ResNet128,
    count_parameters,
    resnet64,
    resnet128,
    to_input,
)
from retinakit.vision.models import PAPER_PARAMETERS, build_model

torch.set_num_threads(1)


@pytest.mark.parametrize("factory,paper", [(resnet64, 155_000), (resnet128, 174_000)])
def test_parameter_counts_match_the_paper_within_3_percent(factory, paper):
    model = factory()
    n = count_parameters(model)
    assert abs(n - paper) / paper < 0.03
    assert PAPER_PARAMETERS[model.architecture] == paper


def test_exact_parameter_counts():
    # conv weights (no bias: BN follows) + BN affine + 1x1 projection + fc
    r64 = 27 * 64 + 4 * 9 * 64 * 64 + 64 * 64 + 6 * 2 * 64 + 64 * 2 + 2
    r128 = (
        27 * 18
        + 2 * 9 * 18 * 18
        + 9 * 18 * 128
        + 9 * 128 * 128
        + 18 * 128
        + 2 * (3 * 18 + 3 * 128)
        + 128 * 2
        + 2
    )
    assert count_parameters(resnet64()) == r64 == 154_178
    assert count_parameters(resnet128()) == r128 == 177_948


def test_layers_follow_tables_i_and_ii():
    for model, c1, c3 in ((resnet64(), 64, 64), (resnet128(), 18, 128)):
        convs = [m for m in model.modules() if isinstance(m, torch.nn.Conv2d)]
        three = [c for c in convs if c.kernel_size == (3, 3)]
        assert len(three) == 5
        assert [c.out_channels for c in three] == [c1, c1, c1, c3, c3]
        assert [c.stride for c in three] == [(1, 1)] * 3 + [(2, 2), (1, 1)]
        (proj,) = [c for c in convs if c.kernel_size == (1, 1)]
        assert proj.stride == (2, 2) and (proj.in_channels, proj.out_channels) == (c1, c3)
        assert sum(isinstance(m, torch.nn.BatchNorm2d) for m in model.modules()) == 6
        assert model.fc.in_features == c3 and model.fc.out_features == 2


@pytest.mark.parametrize("factory,dim", [(resnet64, 64), (resnet128, 128)])
@pytest.mark.parametrize("size", [(16, 24), (21, 37)])
def test_output_and_feature_shapes_any_input_size(factory, dim, size):
    model = factory().eval()
    x = torch.randint(0, 256, (3, 3, *size), dtype=torch.uint8)
    out = model(x)
    assert out.shape == (3, 2)
    assert torch.all(out.abs() <= 1)
    assert model.features(x).shape == (3, dim)
    assert model.feature_dim == dim


def test_uint8_and_float_inputs_agree_and_normalisation_is_applied():
    model = resnet128().eval()
    x = torch.randint(0, 256, (2, 3, 16, 24), dtype=torch.uint8)
    assert torch.equal(model(x), model(x.float()))
    before = model(x)
    model.set_normalisation([10.0, 20.0, 30.0], [40.0, 50.0, 60.0])
    assert torch.equal(model.mean, torch.tensor([10.0, 20.0, 30.0]))
    assert not torch.allclose(before, model(x))
    # the normalisation travels in the state dict
    other = resnet128().eval()
    other.load_state_dict(model.state_dict())
    assert torch.equal(other(x), model(x))


def test_features_are_the_network_without_fc():
    model = resnet64().eval()
    x = torch.randint(0, 256, (2, 3, 16, 24), dtype=torch.uint8)
    assert torch.allclose(torch.tanh(model.fc(model.features(x))), model(x))


def test_to_input_makes_channel_first():
    images = np.arange(2 * 4 * 5 * 3, dtype=np.uint8).reshape(2, 4, 5, 3)
    x = to_input(images)
    assert x.shape == (2, 3, 4, 5) and x.dtype == torch.uint8
    assert x[1, 2, 3, 4] == images[1, 3, 4, 2]
    assert to_input(images[0]).shape == (1, 3, 4, 5)
    with pytest.raises(ValueError, match=r"\(B, H, W, 3\)"):
        to_input(np.zeros((2, 4, 5), np.uint8))


def test_factories_and_classes():
    assert isinstance(resnet64(), ResNet64) and isinstance(resnet128(), ResNet128)
    assert isinstance(build_model("resnet128"), CorticalResNet)
    assert set(ARCHITECTURES) == {f"{base}{coord}{head}" for base in ("resnet64", "resnet128")
                                  for coord in ("", "_coord")
                                  for head in ("", "_spatial", "_spatial_offset",
                                               "_spatial_offset_context")}
    with pytest.raises(ValueError, match="unknown architecture 'resnet50'"):
        build_model("resnet50")
    with pytest.raises(ValueError, match=r"\(B, 3, H, W\)"):
        resnet64()(torch.zeros(1, 1, 8, 8))


def test_coord_networks_add_two_exact_coordinate_channels():
    from retinakit.vision.models import with_coordinates

    x = torch.zeros(2, 3, 4, 5)
    out = with_coordinates(x)
    assert out.shape == (2, 5, 4, 5)
    np.testing.assert_allclose(out[1, 3, 2].numpy(), [-1, -0.5, 0, 0.5, 1])  # columns
    np.testing.assert_allclose(out[0, 4, :, 0].numpy(), [-1, -1 / 3, 1 / 3, 1], atol=1e-6)
    for base in ("resnet64", "resnet128"):
        coord, plain = build_model(f"{base}_coord"), build_model(base)
        width = ARCHITECTURES[base][0]
        assert count_parameters(coord) - count_parameters(plain) == 2 * 9 * width
        assert coord.conv1.in_channels == 5 and coord.feature_dim == plain.feature_dim


def test_coord_features_say_where_a_blob_is():
    """The same blob at two places: pooled features of a plain network (zero padding aside)
    cannot tell them apart; the coordinate channels make them differ."""
    torch.manual_seed(0)
    a, b = torch.zeros(1, 3, 32, 32), torch.zeros(1, 3, 32, 32)
    a[..., 10:14, 10:14] = 255
    b[..., 18:22, 18:22] = 255
    for arch, differ in (("resnet64", False), ("resnet64_coord", True)):
        model = build_model(arch).eval()
        with torch.no_grad():
            fa, fb = model.features(a), model.features(b)
        assert (not torch.allclose(fa, fb, atol=1e-5)) == differ, arch


def test_coord_network_traces_and_exports_to_onnx(tmp_path):
    import onnxruntime as ort

    model = build_model("resnet64_coord").eval()
    x = torch.randint(0, 256, (2, 3, 42, 76), dtype=torch.uint8)
    other = torch.randint(0, 256, (2, 3, 42, 76), dtype=torch.uint8)
    with torch.no_grad():
        traced = torch.jit.trace(model, x)
        np.testing.assert_allclose(traced(other).numpy(), model(other).numpy(), atol=1e-6)
        path = tmp_path / "coord.onnx"
        torch.onnx.export(model, (x.float(),), str(path), input_names=["input"], dynamo=False,
                          opset_version=17)
    session = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    got = session.run(None, {"input": other.float().numpy()})[0]
    np.testing.assert_allclose(got, model(other.float()).detach().numpy(), atol=1e-4)
