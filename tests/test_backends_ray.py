"""``--backend ray``: the same artifacts as the local backend, worker faults, driver kills, bad
addresses. One local Ray instance (``ray_cluster`` in conftest.py) serves every test."""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np
import pytest

from retinakit.artifacts import partial_path_for, read_info
from retinakit.backends import FAULT_ENV, Backend
from retinakit.collect import CollectConfig, collect
from tests.killing import run_and_kill

#: Tiny images; 8 samples in episodes of 3 (the last one partial): 3 blocks.
SMALL = {"n": 8, "seed": 5, "width": 64, "height": 40, "renderer": "tiny", "episode_length": 3}
IMAGE_ROWS = ("images", "labels/target_uv", "labels/ee_xy", "labels/object_xyz",
              "labels/episode", "labels/step", "labels/guided", "labels/object",
              "camera/view_matrix", "camera/projection_matrix")
RAY = Backend("ray", workers=2)


def assert_same_rows(a: Path, b: Path, names: tuple[str, ...]) -> None:
    """Every named dataset equal, and the configs equal but for the backend."""
    with h5py.File(a, "r") as fa, h5py.File(b, "r") as fb:
        for name in names:
            np.testing.assert_array_equal(fa[name][()], fb[name][()], err_msg=name)
        for key in ("rows_done", "seed", "renderer"):
            if key in fa.attrs:
                assert fa.attrs[key] == fb.attrs[key], key
    ca, cb = read_info(a).config, read_info(b).config
    assert {**ca, "backend": None} == {**cb, "backend": None}


@pytest.fixture(scope="module")
def local_images(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("local") / "images.h5"
    return collect(CollectConfig(**SMALL), out, progress=False)


def test_collect_on_ray_equals_local(ray_cluster, local_images, tmp_path) -> None:
    out = collect(CollectConfig(**SMALL), tmp_path / "ray.h5", progress=False, backend=RAY)
    assert_same_rows(local_images, out, IMAGE_ROWS)
    assert read_info(out).config["backend"] == "ray"
    assert read_info(local_images).config["backend"] == "local"


def test_collect_worker_killed_mid_task_is_retried(ray_cluster, local_images, tmp_path,
                                                   monkeypatch) -> None:
    marker = tmp_path / "fault.marker"
    monkeypatch.setenv(FAULT_ENV, f"{marker}:1")  # the worker running block 1 dies, once
    out = collect(CollectConfig(**SMALL), tmp_path / "ray.h5", progress=False, backend=RAY)
    assert marker.exists()
    assert_same_rows(local_images, out, IMAGE_ROWS)
