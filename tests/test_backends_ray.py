"""``--backend ray``: the same artifacts as the local backend (collect, convert, agent
evaluation), a worker killed mid-task, a killed driver resumed, the head restarted between a
conversion's tasks, the workers on the driver's retina path, a bad address and a missing ray.
One local Ray instance (``ray_cluster`` in conftest.py, 2 CPUs) serves every test (the head
restart starts it again as it was)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest
from typer.testing import CliRunner

from retinakit.agent import EvaluateAgentConfig, evaluate_agent, write_agent_evaluation
from retinakit.artifacts import partial_path_for, read_info
from retinakit.backends import FAULT_ENV, RAY_MISSING, Backend, WorkerError, ordered_map
from retinakit.data.collect import CollectConfig, collect
from retinakit.data.convert import ConvertConfig, convert
from retinakit.retina import Retina, SSNNConfig, fast, generate_ssnn
from retinakit_cli.main import app
from tests.cli_entry import ROOT
from tests.killing import run_and_kill

pytestmark = pytest.mark.integration  # make test-integration (.ci/run's second step)

#: Tiny images; 8 samples in episodes of 3 (the last one partial): 3 blocks.
SMALL = {"n": 8, "seed": 5, "width": 64, "height": 40, "renderer": "tiny", "episode_length": 3}
IMAGE_ROWS = ("images", "labels/target_uv", "labels/ee_xy", "labels/object_xyz",
              "labels/episode", "labels/step", "labels/guided", "labels/object",
              "camera/view_matrix", "camera/projection_matrix")
CORTICAL_ROWS = ("cortical", "labels/target_uv", "labels/episode", "labels/object",
                 "camera/view_matrix")
EVALUATION_ROWS = ("episode_rewards", "success", "moves_needed", "final_uv", "final_error_px",
                   "step_rewards", "step_uv", "seen_uv", "group", "objects", "final_ee_xy",
                   "objects_xyz")
ZOO_AGENT = ROOT / "model_cards/ddpg_dynamics/ddpg_dynamics.h5"
RAY = Backend("ray", workers=2)


def assert_same(a: Path, b: Path, names: tuple[str, ...]) -> None:
    """Every named dataset equal, and the configs equal but for the backend."""
    with h5py.File(a, "r") as fa, h5py.File(b, "r") as fb:
        for name in names:
            np.testing.assert_array_equal(fa[name][()], fb[name][()], err_msg=name)
        for key in ("rows_done", "seed", "renderer", "metrics"):
            if key in fa.attrs:
                assert fa.attrs[key] == fb.attrs[key], key
    ca, cb = read_info(a).config, read_info(b).config
    assert {**ca, "backend": None, "out": None} == {**cb, "backend": None, "out": None}


@pytest.fixture(scope="module")
def local_images(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("local") / "images.h5"
    return collect(CollectConfig(**SMALL), out, progress=False)


def test_collect_on_ray_equals_local_with_a_worker_killed_mid_task(
        ray_cluster, local_images, tmp_path, monkeypatch) -> None:
    marker = tmp_path / "fault.marker"
    monkeypatch.setenv(FAULT_ENV, f"{marker}:1")  # the worker running block 1 dies, once
    out = collect(CollectConfig(**SMALL), tmp_path / "ray.h5", progress=False, backend=RAY)
    assert marker.exists()  # it died, was restarted and its block retried: no row lost or doubled
    assert_same(local_images, out, IMAGE_ROWS)
    assert read_info(out).config["backend"] == "ray"
    assert read_info(local_images).config["backend"] == "local"


def test_a_worker_that_keeps_dying_names_its_episode(ray_cluster, tmp_path, monkeypatch):
    monkeypatch.setenv(FAULT_ENV, f"{tmp_path / 'fault.marker'}:1")
    no_retries = Backend("ray", workers=2, max_retries=0)
    with pytest.raises(WorkerError, match=r"^episode 1 \(rows 3-5\): its Ray worker died"):
        collect(CollectConfig(**SMALL), tmp_path / "ray.h5", progress=False, backend=no_retries)


#: Where one value in 10^5 that rounds differently shows (tests/test_retina_fast.py: the
#: retina's native and torch paths differ in about one of these 793,800 uint8 values):
#: 60 noise images of 160x100, a 2,000-node retina.
NOISE = {"n": 60, "width": 160, "height": 100}
NOISE_ROWS = ("cortical", "labels/target_uv", "labels/episode", "labels/step")


@pytest.fixture(scope="module")
def noise_convert(tmp_path_factory) -> dict[str, Path]:
    """The noise images, their retina and their conversion on the local backend."""
    from tests.test_convert import write_images

    folder = tmp_path_factory.mktemp("noise")
    images = write_images(folder / "images.h5", seed=4, **NOISE)
    pts = generate_ssnn(SSNNConfig(nodes=2000, iterations=100, seed=1))
    retina = folder / "retina.h5"
    Retina.build(pts, image_size=(NOISE["width"], NOISE["height"])).save(retina)
    local = convert(_noise_config(images, retina, folder / "local.h5"), show_progress=False)
    return {"images": images, "retina": retina, "local": local}


def _noise_config(images: Path, retina: Path, out: Path) -> ConvertConfig:
    return ConvertConfig(images=str(images), retina=str(retina), out=str(out), scale=0.7,
                         batch_size=8)


def test_convert_on_ray_equals_local_with_a_worker_killed_mid_task(
        ray_cluster, noise_convert, tmp_path, monkeypatch) -> None:
    """Every worker takes the driver's retina path (recorded in the file)."""
    marker = tmp_path / "fault.marker"
    monkeypatch.setenv(FAULT_ENV, f"{marker}:2")  # the worker converting rows 16-23 dies, once
    cfg = _noise_config(noise_convert["images"], noise_convert["retina"], tmp_path / "ray.h5")
    out = convert(cfg, show_progress=False, backend=RAY)
    assert marker.exists()
    assert_same(noise_convert["local"], out, NOISE_ROWS)
    here = Retina.load(noise_convert["retina"]).path(3)
    assert read_info(out).attrs["retina_path"] == read_info(noise_convert["local"]).attrs[
        "retina_path"] == here


def test_a_driver_on_torch_gives_its_ray_workers_torch(ray_cluster, noise_convert, tmp_path,
                                                        monkeypatch) -> None:
    """RETINAKIT_RETINA_BACKEND=torch in the driver only: the Ray workers, whose own choice
    would be native where the extension is built, take torch too; the bytes are the local
    torch conversion's, which differ from the native one's where a value falls near .5."""
    monkeypatch.setenv(fast.BACKEND_ENV, "torch")
    cfg = _noise_config(noise_convert["images"], noise_convert["retina"], tmp_path / "ray.h5")
    out = convert(cfg, show_progress=False, backend=RAY)
    local = convert(ConvertConfig(**{**cfg.__dict__, "out": str(tmp_path / "local.h5")}),
                    show_progress=False)
    assert_same(local, out, NOISE_ROWS)
    assert read_info(out).attrs["retina_path"] == read_info(local).attrs["retina_path"] == "torch"


def test_every_ray_worker_is_given_the_drivers_retina_path(ray_cluster, monkeypatch) -> None:
    """Any stage, not only convert: the workers' backend="auto" takes the driver's path (here
    torch, which a worker with the extension would not take by itself; a driver on native
    gives them native, which the conversions above run under)."""
    from tests.worker_tasks import auto_retina_path

    monkeypatch.setenv(fast.BACKEND_ENV, "torch")
    assert list(ordered_map(auto_retina_path, range(4), backend=RAY)) == [("torch", "torch")] * 4


def test_convert_resumed_on_ray_after_the_head_restarted_equals_local(
        ray_cluster, noise_convert, tmp_path) -> None:
    """Stopped after its first batches, the head restarted (every actor and object gone), the
    conversion resumed on the new head: the same bytes as the local backend's."""
    from tests.conftest import start_local_ray

    cfg = _noise_config(noise_convert["images"], noise_convert["retina"], tmp_path / "ray.h5")

    def stop(rows_done: int) -> None:
        if rows_done >= 16:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        convert(cfg, show_progress=False, backend=RAY, on_batch=stop)
    ray_cluster.shutdown()
    start_local_ray(ray_cluster)
    with h5py.File(partial_path_for(tmp_path / "ray.h5"), "r") as fh:
        assert fh.attrs["rows_done"] == 16
    out = convert(cfg, resume=True, show_progress=False, backend=RAY)
    assert_same(noise_convert["local"], out, NOISE_ROWS)


def test_agent_evaluation_on_ray_equals_local(ray_cluster, tmp_path) -> None:
    cfg = EvaluateAgentConfig(agent=str(ZOO_AGENT), episodes=6, steps=3, object="cube,duck",
                              width=64, height=40)
    outs = []
    for name, backend in (("local", None), ("ray", RAY)):
        result = evaluate_agent(cfg, show_progress=False, backend=backend)
        outs.append(write_agent_evaluation(cfg, result, tmp_path / f"{name}.h5", backend))
    assert_same(*outs, EVALUATION_ROWS)
    assert read_info(outs[1]).config["backend"] == "ray"


def test_agent_training_on_ray_equals_local(ray_cluster, tmp_path) -> None:
    from retinakit.agent import train_agent
    from retinakit.agent.artifact import load
    from tests.test_agent_train import tiny_config

    cfg = tiny_config(steps=200, eval_every=100, seeds=(0, 1))
    runs = {name: train_agent(cfg, tmp_path / f"{name}.h5", show_progress=False, plot=False,
                              backend=backend)
            for name, backend in (("local", None), ("ray", RAY))}
    np.testing.assert_array_equal(runs["local"].rewards, runs["ray"].rewards)
    obs = np.random.default_rng(0).uniform(-1, 1, (8, 4)).astype(np.float32)
    for seed in (0, 1):  # every seed's weights, not only the curve
        actions = [load(runs[name].path, seed=seed).predict(obs)[0] for name in runs]
        np.testing.assert_array_equal(*actions)
    assert read_info(runs["ray"].path).config["backend"] == "ray"


def test_vision_evaluation_and_sweep_on_ray_equal_local(ray_cluster, tmp_path) -> None:
    """A vision model's batches, and a train-vision sweep of 2 seeds (a run per worker)."""
    from retinakit.vision.evaluate import EvaluateVisionConfig, evaluate_vision
    from retinakit.vision.train import sweep_configs, train_vision_sweep
    from tests.test_agent_train import build_tiny_vision
    from tests.test_vision_train import tiny_config

    model = build_tiny_vision(tmp_path / "v", n_images=32)
    data = tmp_path / "v" / "cortical.h5"
    cfg = EvaluateVisionConfig(model=str(model), data=str(data), batch_size=8, device="cpu")
    local = evaluate_vision(cfg, show_progress=False)
    remote = evaluate_vision(cfg, show_progress=False, backend=RAY)
    np.testing.assert_array_equal(local.predictions, remote.predictions)
    np.testing.assert_array_equal(local.index, remote.index)
    runs = {}
    for name, backend in (("local", None), ("ray", RAY)):
        sweep = sweep_configs(tiny_config(data, tmp_path / f"{name}.h5", epochs=1, arch="resnet64"),
                              (), (0, 1))
        runs[name] = train_vision_sweep(sweep, show_progress=False, backend=backend)
    assert [r.path.name for r in runs["ray"]] == ["ray_resnet64_seed0.h5", "ray_resnet64_seed1.h5"]
    for a, b in zip(runs["local"], runs["ray"], strict=True):
        assert a.history["train_loss"] == b.history["train_loss"]
        assert read_info(b.path).config["backend"] == "ray"


_DRIVER = """
import json, sys, time
from pathlib import Path
from retinakit.backends import Backend
from retinakit.data.collect import CollectConfig, collect
collect(CollectConfig(**json.loads(sys.argv[1])), Path(sys.argv[2]), resume=True,
        progress=False, backend=Backend("ray", address=sys.argv[3], workers=2),
        on_block=lambda done: (print("rows_done", done, flush=True), time.sleep(60)))
"""


def test_killed_ray_driver_resumes_on_either_backend(ray_cluster, local_images, tmp_path):
    """A driver SIGKILLed after its first block; --resume finishes it, here on the local
    backend; and a local run interrupted is finished on Ray."""
    out = tmp_path / "killed.h5"
    address = ray_cluster.get_runtime_context().gcs_address
    run_and_kill(_DRIVER, [json.dumps(SMALL), str(out), address], out, "late")
    with h5py.File(partial_path_for(out), "r") as fh:
        assert fh.attrs["rows_done"] == 3
    collect(CollectConfig(**SMALL), out, resume=True, progress=False)
    assert_same(local_images, out, IMAGE_ROWS)

    other = tmp_path / "interrupted.h5"

    def stop(rows_done: int) -> None:
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        collect(CollectConfig(**SMALL), other, on_block=stop, progress=False)
    collect(CollectConfig(**SMALL), other, resume=True, progress=False, backend=RAY)
    assert_same(local_images, other, IMAGE_ROWS)
    assert read_info(other).config["backend"] == "ray"  # the run that finished it


def test_unreachable_cluster_is_one_line(tmp_path) -> None:
    """In a process of its own: this one may be connected to the test cluster already."""
    pytest.importorskip("ray")
    out = tmp_path / "images.h5"
    code = (f"import sys; sys.path.insert(0, {str(ROOT)!r}); "
            "from tests.cli_entry import main; main()")
    args = ["collect", "--n", "2", "--width", "64", "--height", "40", "--renderer", "tiny",
            "--out", str(out), "--backend", "ray", "--ray-address", "127.0.0.1:9"]
    env = {k: v for k, v in os.environ.items() if k != "RAY_ADDRESS"}
    result = subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True,
                            timeout=120, env=env)
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert result.returncode == 1, result.stderr
    assert len(lines) == 1, result.stderr
    assert "--ray-address 127.0.0.1:9: no Ray cluster answers there" in lines[0]
    assert not out.exists() and not partial_path_for(out).exists()


def test_missing_ray_is_one_line(tmp_path, monkeypatch) -> None:
    monkeypatch.setitem(sys.modules, "ray", None)  # `import ray` fails as if not installed
    out = tmp_path / "images.h5"
    result = CliRunner().invoke(app, ["collect", "--n", "2", "--width", "64", "--height", "40",
                                      "--out", str(out), "--backend", "ray"])
    assert result.exit_code == 1
    assert result.output.strip().splitlines() == [f"error: {RAY_MISSING}"]
    assert not out.exists() and not partial_path_for(out).exists()
