"""Tests of retinakit.integrity: checksums written with every artifact, verified by readers,
NaN results refused, and `retinakit verify`."""

from __future__ import annotations

import shutil
import subprocess
import zlib
from pathlib import Path

import h5py
import numpy as np
import pytest
import torch

from retinakit.artifacts import (
    ArtifactWriter,
    append_compressed_rows,
    append_rows,
    compress_row,
    create_rows,
    iter_rows,
    open_artifact,
    partial_path_for,
    read_compressed_rows,
)
from retinakit.errors import DamagedError, NonFiniteError
from retinakit.integrity import (
    CHECKSUMS_ATTR,
    SHA256_ATTR,
    fletcher32,
    read_verified,
    require_finite,
    seal,
    verify_file,
    verify_paths,
)
from retinakit.vision import train_vision
from tests.cli_entry import COMMAND, ROOT
from tests.test_vision_train import tiny_config, write_blob_cortical

torch.set_num_threads(1)


def run_cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([*COMMAND, *args], capture_output=True, text=True, timeout=300)


def error_lines(done: subprocess.CompletedProcess) -> list[str]:
    return [line for line in done.stderr.splitlines() if line.startswith("error:")]


def overwrite(path: Path, offset: int, data: bytes) -> None:
    """Write ``data`` over the file's bytes at ``offset`` (the HDF5 structure stays intact)."""
    with open(path, "r+b") as fh:
        fh.seek(offset)
        fh.write(data)


@pytest.fixture(scope="module")
def trained(tmp_path_factory) -> tuple[Path, Path]:
    folder = tmp_path_factory.mktemp("integrity")
    data = write_blob_cortical(folder / "cortical.h5", n=48, size=(16, 24))
    model = train_vision(tiny_config(data, folder / "vision.h5", epochs=1),
                         show_progress=False).path
    return data, model


def _largest_weight(path: Path) -> tuple[str, int, int]:
    """Name, file offset and byte size of the largest weight dataset (contiguous)."""
    with h5py.File(path, "r") as fh:
        group = fh["weights"]
        name = max(group, key=lambda k: group[k].nbytes)
        ds = group[name]
        return ds.name, int(ds.id.get_offset()), int(ds.nbytes)


def test_fletcher32_is_hdf5s(tmp_path):
    """The numpy Fletcher-32 gives the checksum HDF5 stores after a chunk (odd sizes, all-0xff
    words whose sums reduce to 0xffff, zeros)."""
    rng = np.random.default_rng(0)
    cases = [rng.integers(0, 256, n, dtype=np.uint8) for n in (1, 2, 3, 719, 720, 721, 100_001)]
    cases += [np.zeros(10, np.uint8), np.full(1001, 255, np.uint8),
              np.full(200_000, 255, np.uint8)]
    with h5py.File(tmp_path / "f.h5", "w") as fh:
        for i, values in enumerate(cases):
            for compression in (None, "gzip"):
                ds = fh.create_dataset(f"d{i}{compression}", data=values, chunks=values.shape,
                                       fletcher32=True, compression=compression)
                raw = ds.id.read_direct_chunk((0,))[1]
                assert fletcher32(raw[:-4]) == int.from_bytes(raw[-4:], "little"), (i, compression)


def test_every_dataset_of_a_finished_artifact_is_checksummed(trained):
    _, model = trained
    with open_artifact(model, "vision_model") as fh:
        assert int(fh.attrs[CHECKSUMS_ATTR]) == 1
        datasets: list[h5py.Dataset] = []
        fh.visititems(lambda _, o: datasets.append(o) if isinstance(o, h5py.Dataset) else None)
        assert datasets
        for ds in datasets:
            assert ds.fletcher32 or SHA256_ATTR in ds.attrs, ds.name
        assert fh["history/val_loss"].fletcher32  # row datasets: HDF5 checks each chunk
        assert SHA256_ATTR in fh["weights"][next(iter(fh["weights"]))].attrs
    verdict = verify_file(model)
    assert verdict.status == "ok" and not verdict.damaged and verdict.checked == len(datasets)


def test_corrupted_weights_get_one_line_and_exit_1(trained, tmp_path):
    """The issue's case: 4 KiB of garbage in the middle of a weight, the HDF5 structure
    intact: evaluate names the file and the dataset in one line and exits 1; verify too."""
    data, clean = trained
    model = tmp_path / "damaged.h5"
    shutil.copyfile(clean, model)
    name, offset, size = _largest_weight(model)
    assert size > 3 * 4096
    overwrite(model, offset + size // 2, np.random.default_rng(1).bytes(4096))

    evaluated = run_cli("evaluate", str(model), "--data", str(data), "--device", "cpu",
                        "--num-threads", "1", "--out", str(tmp_path / "eval.h5"))
    assert evaluated.returncode == 1, evaluated.stdout + evaluated.stderr
    lines = evaluated.stderr.strip().splitlines()
    assert len(lines) == 1, evaluated.stderr
    assert str(model) in lines[0] and name in lines[0] and "damaged" in lines[0]
    assert "Traceback" not in evaluated.stderr and "mse" not in evaluated.stdout
    assert not (tmp_path / "eval.h5").exists()

    checked = run_cli("verify", str(model), str(clean))
    assert checked.returncode == 1
    assert f"{model}: damaged (dataset {name})" in checked.stderr
    assert f"{clean}: ok" in checked.stdout


def test_damaged_image_chunk_is_named_where_it_is_read(trained, tmp_path):
    data, model = trained
    damaged = tmp_path / "cortical.h5"
    shutil.copyfile(data, damaged)
    with h5py.File(damaged, "r") as fh:
        ds = fh["cortical"]
        assert ds.fletcher32
        info = ds.id.get_chunk_info(0)
    overwrite(damaged, info.byte_offset + info.size // 2, b"\xa5" * 16)

    with open_artifact(damaged, "cortical") as fh:
        with pytest.raises(DamagedError, match=r"dataset /cortical is damaged"):
            for _ in iter_rows(fh["cortical"], 8):
                pass
    verdict = verify_file(damaged)
    assert verdict.failed and verdict.damaged == ["/cortical"]
    evaluated = run_cli("evaluate", str(model), "--data", str(damaged), "--device", "cpu",
                        "--num-threads", "1")
    assert evaluated.returncode == 1 and "Traceback" not in evaluated.stderr
    [line] = error_lines(evaluated)  # the progress bar drawn before it aside
    assert f"{damaged}: dataset /cortical is damaged" in line


def test_nan_weights_are_refused(trained, tmp_path):
    """A model whose weights are NaN (checksums intact: it was written so) is not evaluated."""
    data, clean = trained
    model = tmp_path / "nan.h5"
    shutil.copyfile(clean, model)
    name, _, _ = _largest_weight(model)
    with h5py.File(model, "a") as fh:
        fh[name][...] = np.nan
        seal(fh)
    evaluated = run_cli("evaluate", str(model), "--data", str(data), "--device", "cpu",
                        "--num-threads", "1", "--out", str(tmp_path / "eval.h5"))
    assert evaluated.returncode == 1
    lines = evaluated.stderr.strip().splitlines()
    assert len(lines) == 1 and f"weight {name} came out NaN" in lines[0], evaluated.stderr
    assert not (tmp_path / "eval.h5").exists()
    assert run_cli("verify", str(model)).returncode == 0  # not damaged: refused for NaN


def test_nan_results_are_refused():
    require_finite(np.array([0.0, 1.0]), "x")
    with pytest.raises(NonFiniteError, match=r"^mse came out NaN \(it\)"):
        require_finite(float("nan"), "mse")
    with pytest.raises(NonFiniteError, match=r"came out infinite \(1 of 3 values\)"):
        require_finite([1.0, np.inf, 2.0], "losses")


def test_nan_training_loss_stops_and_keeps_the_partial_file(tmp_path):
    data = write_blob_cortical(tmp_path / "cortical.h5", n=32, size=(16, 24))
    with h5py.File(data, "a") as fh:  # a NaN target: the first batch's loss is NaN
        fh["labels/target_uv"][0] = np.nan
        seal(fh)
    out = tmp_path / "vision.h5"
    with pytest.raises(NonFiniteError, match=r"the (training|validation) loss came out nan"):
        train_vision(tiny_config(data, out, epochs=1), show_progress=False)
    assert not out.exists()
    with h5py.File(partial_path_for(out), "r") as fh:  # kept, as a resumable partial file
        assert int(fh.attrs["checkpoints_done"]) >= 1 and int(fh.attrs["epochs_done"]) == 0


def test_old_files_without_checksums_load_and_verify(tmp_path):
    """A model written before checksums (a zoo file with its checksums taken off): it loads,
    verify says so and passes."""
    from retinakit.integrity import unseal
    from retinakit.vision.api import load

    old = tmp_path / "old" / "resnet64_downscale.h5"
    old.parent.mkdir()
    shutil.copyfile(ROOT / "model_cards" / "resnet64_downscale" / "resnet64_downscale.h5", old)
    with h5py.File(old, "a") as fh:
        unseal(fh)
    load(old)
    verdict = verify_file(old)
    assert verdict.status == "no checksums recorded" and not verdict.failed
    checked = run_cli("verify", str(old.parent))
    assert checked.returncode == 0 and "no checksums recorded" in checked.stdout


def test_the_shipped_zoo_carries_checksums_and_verifies():
    checked = run_cli("verify", str(ROOT / "model_cards"))
    assert checked.returncode == 0, checked.stdout + checked.stderr
    lines = checked.stdout.strip().splitlines()
    assert len(lines) == len(list((ROOT / "model_cards").glob("*/*.h5"))) >= 8
    assert all(": ok (" in line for line in lines), lines


def test_precompressed_rows_carry_the_checksum_and_merge_copies_it(tmp_path):
    rows = np.random.default_rng(2).integers(0, 255, (5, 8, 8, 3), dtype=np.uint8)
    with ArtifactWriter(tmp_path / "a.h5", "images", config={}) as w:
        ds = create_rows(w.file, "images", (8, 8, 3), "uint8", rows_per_chunk=1)
        append_compressed_rows(ds, [compress_row(r) for r in rows])
        raw = read_compressed_rows(ds, 0, 5)
    assert [len(zlib.decompress(c)) for c in raw] == [192] * 5  # the checksum stripped
    with ArtifactWriter(tmp_path / "b.h5", "images", config={}) as w:  # summed in a worker
        ds = create_rows(w.file, "images", (8, 8, 3), "uint8", rows_per_chunk=1)
        append_compressed_rows(ds, [compress_row(r, checksum=True) for r in rows],
                               checksummed=True)
        old = w.file.create_dataset("old", shape=(0, 8, 8, 3), maxshape=(None, 8, 8, 3),
                                    chunks=(1, 8, 8, 3), dtype="uint8", compression="gzip")
        append_compressed_rows(old, read_compressed_rows(ds, 0, 5, checksummed=True),
                               checksummed=True)  # a dataset begun before checksums
        assert [len(c) for c in read_compressed_rows(old, 0, 5, checksummed=True)] == \
            [len(c) for c in read_compressed_rows(ds, 0, 5, checksummed=True)]
    for name in ("a.h5", "b.h5"):
        with open_artifact(tmp_path / name) as fh:  # HDF5 accepted every checksum
            assert np.array_equal(fh["images"][:], rows)
    with open_artifact(tmp_path / "b.h5") as fh:
        assert not fh["old"].fletcher32 and np.array_equal(fh["old"][:], rows)
    assert verify_file(tmp_path / "a.h5").status == "ok"
    with h5py.File(tmp_path / "a.h5", "r") as fh:
        info = fh["images"].id.get_chunk_info(3)
    overwrite(tmp_path / "a.h5", info.byte_offset + 2, b"\x00\x01\x02")
    with open_artifact(tmp_path / "a.h5") as fh, pytest.raises(DamagedError, match="row 3"):
        read_compressed_rows(fh["images"], 0, 5)


def test_sha256_mismatch_in_a_small_dataset(tmp_path):
    with ArtifactWriter(tmp_path / "r.h5", "retina", config={}) as w:
        w.file.create_dataset("values", data=np.arange(10.0))
        w.file.create_dataset("scalar", data=3.0)
        append_rows(create_rows(w.file, "rows", (), "int32"), np.arange(4))
    with h5py.File(tmp_path / "r.h5", "a") as fh:
        assert read_verified(fh["values"]).tolist() == list(np.arange(10.0))
        fh["values"][3] = 7.0  # changed behind the checksum's back
    with h5py.File(tmp_path / "r.h5", "r") as fh:
        with pytest.raises(DamagedError, match=r"r.h5: dataset /values is damaged"):
            read_verified(fh["values"])
    [verdict] = verify_paths([tmp_path])
    assert verdict.failed and verdict.damaged == ["/values"]


def test_an_export_whose_outputs_overflow_is_refused(tmp_path):
    """Finite weights whose outputs are not (a weight near float32's largest) export nothing."""
    from retinakit.zoo.export import ExportConfig, export_model

    model = tmp_path / "overflow.h5"
    shutil.copyfile(ROOT / "model_cards" / "resnet64_downscale" / "resnet64_downscale.h5", model)
    name, _, _ = _largest_weight(model)
    with h5py.File(model, "a") as fh:
        fh[name][...] = np.float32(3e38)
        seal(fh)
    with pytest.raises(NonFiniteError, match=r"its outputs on the export's sample inputs came"):
        export_model(ExportConfig(artifact=str(model), out=str(tmp_path / "exported")))
    assert not any((tmp_path / "exported").glob("*.pt"))


def test_an_agent_with_a_nan_network_is_refused(tmp_path):
    from retinakit.agent.artifact import load, model_from_bytes, model_to_bytes

    agent = tmp_path / "agent.h5"
    shutil.copyfile(ROOT / "model_cards" / "ddpg_dynamics" / "ddpg_dynamics.h5", agent)
    with h5py.File(agent, "a") as fh:
        seed = int(fh.attrs["primary_seed"])
        group = fh[f"agents/seed_{seed}"]
        if "actor" in group:  # an inference-only file: the actor's weights
            weights = group["actor/weights"]
            weights[next(iter(weights))][...] = np.nan
        else:  # a full one: the SB3 model's zip
            model = model_from_bytes(group["model"][()])
            with torch.no_grad():
                next(iter(model.actor.parameters())).fill_(float("nan"))
            del group["model"]
            group.create_dataset("model", data=model_to_bytes(model))
        seal(fh)
    with pytest.raises(NonFiniteError, match=rf"agent.h5: seed {seed}'s network \(.+\) came"):
        load(agent)


def test_nan_agent_losses_stop_the_training():
    from types import SimpleNamespace

    from retinakit.agent.policies import PaperDDPG

    training = SimpleNamespace(_n_updates=7)  # the counter the message names
    PaperDDPG._refuse_nonfinite(training, 0.5, -1.0)
    with pytest.raises(NonFiniteError, match=r"critic nan, actor -1.0 \(updates up to 7\)"):
        PaperDDPG._refuse_nonfinite(training, float("nan"), -1.0)


@pytest.mark.parametrize("algo", ["td3", "sac"])
def test_nan_losses_stop_td3_and_sac_which_train_through_sb3(algo):
    """TD3 and SAC update through SB3's own ``train``: the losses it logged are checked after."""
    from types import SimpleNamespace

    from stable_baselines3 import SAC, TD3

    from retinakit.agent.policies import PaperSAC, PaperTD3, refuse_nonfinite_logged_losses

    cls, sb3 = {"td3": (PaperTD3, TD3), "sac": (PaperSAC, SAC)}[algo]
    assert cls.train is not sb3.train  # its train checks what SB3's logged
    logged = {"train/critic_loss": 0.25, "train/actor_loss": -1.0}
    model = SimpleNamespace(_n_updates=5, logger=SimpleNamespace(name_to_value=logged))
    refuse_nonfinite_logged_losses(model)
    logged["train/actor_loss"] = float("inf")
    with pytest.raises(NonFiniteError, match=r"critic 0.25, actor inf \(updates up to 5\)"):
        refuse_nonfinite_logged_losses(model)
