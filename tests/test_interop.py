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
