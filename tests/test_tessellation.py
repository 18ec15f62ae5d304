"""SSNN tessellations: determinism, geometry, the shipped files and loading."""

from __future__ import annotations

import numpy as np
import pytest

from retinakit.errors import ArtifactError, ConfigError
from retinakit.retina.receptive_fields import dist5
from retinakit.retina.tessellation import (
    SHIPPED,
    TESSELLATION_DIR,
    SSNNConfig,
    generate_ssnn,
    learning_rate,
    load_tessellation,
    save_tessellation,
)

SMALL = SSNNConfig(nodes=500, iterations=300, seed=3)


def test_same_seed_same_tessellation_other_seed_differs():
    a = generate_ssnn(SMALL)
    b = generate_ssnn(SMALL)
    c = generate_ssnn(SSNNConfig(nodes=500, iterations=300, seed=4))
    assert np.array_equal(a, b)
    assert not np.allclose(a, c)


def test_nodes_in_unit_disk_sorted_by_eccentricity():
    nodes = generate_ssnn(SMALL)
    assert nodes.shape == (500, 2) and nodes.dtype == np.float64
    ecc = np.hypot(nodes[:, 0], nodes[:, 1])
    assert ecc.max() <= 1.0
    assert np.all(np.diff(ecc) >= 0)


def test_tessellation_is_foveated():
    # Spacing grows with eccentricity: the periphery is several times sparser than the fovea.
    nodes = generate_ssnn(SSNNConfig(nodes=1000, iterations=400, seed=0))
    d5 = dist5(nodes)
    ecc = np.hypot(nodes[:, 0], nodes[:, 1])
    assert d5[ecc > 0.8].mean() > 3 * d5[ecc < 0.1].mean()


def test_learning_rate_schedule():
    cfg = SSNNConfig(iterations=1000)
    assert learning_rate(0, cfg) == 0.1
    assert learning_rate(249, cfg) == 0.1
    assert learning_rate(999, cfg) == pytest.approx(0.0005)
    assert 0.0005 < learning_rate(600, cfg) < 0.1


def test_progress_callback_called_per_iteration():
    seen = []
    generate_ssnn(SSNNConfig(nodes=50, iterations=7), progress=seen.append)
    assert seen == list(range(7))


def test_bad_config_refused():
    with pytest.raises(ConfigError, match="nodes must be >= 8"):
        generate_ssnn(SSNNConfig(nodes=2, iterations=1))


def test_save_load_round_trip(tmp_path):
    nodes = generate_ssnn(SSNNConfig(nodes=64, iterations=20))
    save_tessellation(tmp_path / "t.npy", nodes)
    back = load_tessellation(tmp_path / "t.npy")
    np.testing.assert_allclose(back, nodes, atol=1e-7)
    np.savez(tmp_path / "t.npz", nodes=nodes)
    np.testing.assert_array_equal(load_tessellation(tmp_path / "t.npz"), nodes)


def test_load_missing_or_bad_file(tmp_path):
    with pytest.raises(ArtifactError, match="no such tessellation"):
        load_tessellation(tmp_path / "missing.npy")
    np.save(tmp_path / "bad.npy", np.zeros((3, 3, 3)))
    with pytest.raises(ArtifactError, match=r"expected an \(N, 2\) array"):
        load_tessellation(tmp_path / "bad.npy")


@pytest.mark.parametrize("name,count", [("8k", 8000), ("50k", 50000)])
def test_shipped_tessellations(name, count):
    if not (TESSELLATION_DIR / SHIPPED[name]).exists():
        pytest.skip(f"shipped tessellation {name} not generated yet")
    nodes = load_tessellation(name)
    assert nodes.shape == (count, 2)
    assert np.hypot(nodes[:, 0], nodes[:, 1]).max() <= 1.0 + 1e-6
