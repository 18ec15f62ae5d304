"""Faults at any moment: SIGKILL a stage's command at chosen points, rerun it with ``--resume``
until it finishes, and compare what it wrote with an uninterrupted run's.

A kill point is ``retinakit.artifacts.kill_point``'s test hook (``RETINAKIT_TEST_KILL_AT``):
``"partial-created:1"`` (before anything is flushed), ``"checkpoint:k"`` (the k-th block
written, not yet checkpointed), ``"rename:1"`` (the finished file closed, not yet renamed),
``"agent-checkpoint:k"`` (train-agent's checkpoint folders mid-swap), or ``"seconds:s"`` (a
plain SIGKILL s seconds after the start, wherever the stage is then). A list of points is one
run killed at the first, its ``--resume`` killed at the second, and so on.

The commands run in forks of one server process that imported the stages once
(multiprocessing's forkserver), so a run costs its work, not seconds of imports. Each
command runs as ``retinakit ARGS`` (the CLI's own entry point and error handling).
"""

from __future__ import annotations

import json
import multiprocessing
import os
import signal
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import h5py
import numpy as np

from retinakit.artifacts import KILL_AT_ENV, partial_path_for
from tests.cli_entry import use_checkout_cli

use_checkout_cli()  # before the forkserver's preload imports retinakit_cli: this checkout's

#: What the forkserver imports once: the CLI, every stage the harness runs and what they
#: import on first use (torch's optimisers load torch._dynamo: seconds).
PRELOAD = ("tests.kill_harness", "retinakit_cli.main", "retinakit.data.collect",
           "retinakit.data.convert", "retinakit.vision.train", "retinakit.vision.evaluate",
           "retinakit.agent.train", "retinakit.agent.evaluate", "retinakit.agent.policies",
           "stable_baselines3", "stable_baselines3.ddpg", "torch", "torch._dynamo",
           "torch._inductor", "torch.onnx", "pybullet", "matplotlib", "matplotlib.pyplot",
           "pydantic", "typer._adapters", "cv2")
#: Root attributes that differ between two runs of the same command (ids, clocks, code).
VOLATILE_ATTRS = frozenset({"id", "created_utc", "software", "resumed_software",
                            "extended_from"})
#: How long one command may take before the harness gives up on it.
COMMAND_TIMEOUT_S = 300

_context = None


def _forkserver():
    global _context
    if _context is None:
        _context = multiprocessing.get_context("forkserver")
        _context.set_forkserver_preload(list(PRELOAD))
    return _context


def _run_command(argv: list[str], env: dict[str, str], log: str) -> None:
    """The child: ``retinakit argv`` with ``env`` set, its output appended to ``log``."""
    fd = os.open(log, os.O_WRONLY | os.O_CREAT | os.O_APPEND)
    os.dup2(fd, 1)
    os.dup2(fd, 2)
    os.environ.pop(KILL_AT_ENV, None)
    os.environ.update(env)
    use_checkout_cli()
    from retinakit_cli.main import main

    assert Path(sys.modules["retinakit_cli"].__file__).resolve().parent == \
        Path(__file__).resolve().parents[1] / "cli", "the CLI of another checkout"
    sys.argv = ["retinakit", *argv]
    main()


@dataclass
class Run:
    """One command's end: its exit code (-9: killed) and what it printed."""

    exitcode: int
    output: str


def run_cli(argv: Sequence[str], kill_at: str | None = None, cwd: Path | None = None) -> Run:
    """Run ``retinakit argv`` in a fork of the server; ``kill_at``: a kill point (see the module
    docstring). Returns its exit code and output."""
    ctx = _forkserver()
    log = Path(cwd or ".") / f".run_{time.monotonic_ns()}.log"
    env = {"OMP_NUM_THREADS": os.environ.get("OMP_NUM_THREADS", "1")}
    seconds = None
    if kill_at is not None and kill_at.startswith("seconds:"):
        seconds = float(kill_at.split(":")[1])
    elif kill_at is not None:
        env[KILL_AT_ENV] = kill_at
    proc = ctx.Process(target=_run_command, args=(list(argv), env, str(log)))
    proc.start()
    proc.join(seconds if seconds is not None else COMMAND_TIMEOUT_S)
    if proc.is_alive():
        os.kill(proc.pid, signal.SIGKILL)
        proc.join(60)
        assert seconds is not None, f"retinakit {' '.join(argv)}: still running after " \
                                    f"{COMMAND_TIMEOUT_S} s"
    output = log.read_text() if log.exists() else ""
    log.unlink(missing_ok=True)
    return Run(int(proc.exitcode), output)


@dataclass
class Killed:
    """What one killed-and-resumed run went through."""

    #: The kill points, in order, and the exit code of each killed run (-9, or 0 when a
    #: "seconds" kill came after the run had finished).
    points: list[str]
    exitcodes: list[int] = field(default_factory=list)
    #: Per killed run: what the partial file's progress attributes were after the kill
    #: (``rows_done``, ``epochs_done``; {} when there was no partial file) and its id.
    progress: list[dict] = field(default_factory=list)
    #: What the final ``--resume`` printed.
    output: str = ""


def partial_progress(out: Path) -> dict:
    """The progress attributes and id of ``out``'s partial file ({} when there is none or it
    does not open)."""
    partial = partial_path_for(out)
    if not partial.exists():
        return {}
    try:
        with h5py.File(partial, "r") as fh:
            return {k: _plain(fh.attrs[k]) for k in ("id", "rows_done", "epochs_done",
                                                     "batches_done", "checkpoints_done")
                    if k in fh.attrs}
    except OSError:
        return {"unreadable": True}


def kill_and_resume(argv: Callable[[Path], list[str]], out: Callable[[Path], Path],
                    folder: Path, points: Sequence[str]) -> Killed:
    """Run ``argv(folder)`` killed at each of ``points`` in turn (each run after the first with
    ``--resume``), then ``--resume`` until it finishes (exit 0); ``out(folder)`` is its output.
    A kill that lands after the output was renamed into place needs no rerun."""
    folder.mkdir(parents=True, exist_ok=True)
    record = Killed(list(points))
    args = argv(folder)
    for i, point in enumerate(points):
        run = run_cli(args + (["--resume"] if i else []), kill_at=point, cwd=folder)
        if not point.startswith("seconds:"):
            assert run.exitcode == -signal.SIGKILL, \
                f"kill at {point}: the command exited with {run.exitcode}\n{run.output}"
        record.exitcodes.append(run.exitcode)
        record.progress.append(partial_progress(out(folder)))
    if not (out(folder).exists() and not partial_path_for(out(folder)).exists()) or \
            record.exitcodes[-1] != 0:
        run = run_cli(args + ["--resume"], cwd=folder)
        assert run.exitcode == 0, f"--resume after {points}: exit {run.exitcode}\n{run.output}"
        record.output = run.output
    assert out(folder).exists() and not partial_path_for(out(folder)).exists()
    return record


def _plain(value):
    if isinstance(value, bytes):
        return value.decode()
    if isinstance(value, np.generic):
        return value.item()
    return value


def _attr_value(value, folder: Path):
    """An attribute comparable across runs in two folders: the folder's path as ``<run>``."""
    value = _plain(value)
    if isinstance(value, str):
        return value.replace(str(folder.resolve()), "<run>").replace(str(folder), "<run>")
    return value


def artifact_contents(path: Path, folder: Path, skip: Sequence[str] = ()) -> dict:
    """Every dataset's dtype, shape and bytes and every attribute (of the root, groups and
    datasets) of an artifact, but :data:`VOLATILE_ATTRS` and the names in ``skip`` (datasets,
    groups or attributes, by path: "history/seconds", "agents/seed_0@wall_s")."""
    contents: dict = {}
    skipped = set(skip)

    def attrs_of(name: str, obj) -> None:
        for key, value in obj.attrs.items():
            where = f"{name}@{key}"
            if (name == "" and key in VOLATILE_ATTRS) or where in skipped:
                continue
            value = _attr_value(value, folder)
            if isinstance(value, np.ndarray):  # strings by their text, not their addresses
                value = repr(value.tolist()) if value.dtype.kind == "O" else value.tobytes()
            contents[where] = value

    def visit(name: str, obj) -> None:
        if name in skipped or any(name.startswith(s + "/") for s in skipped):
            return
        attrs_of(name, obj)
        if isinstance(obj, h5py.Dataset):
            data = obj[()]
            if isinstance(data, np.ndarray) and data.dtype.kind != "O":
                contents[name] = (data.dtype.str, data.shape, data.tobytes())
            else:
                contents[name] = (str(obj.dtype), obj.shape, repr(data))

    with h5py.File(path, "r") as fh:
        attrs_of("", fh)
        fh.visititems(visit)
    return contents


def assert_same_artifact(a: Path, a_folder: Path, b: Path, b_folder: Path,
                         skip: Sequence[str] = ()) -> None:
    """``a`` and ``b`` hold the same datasets, byte for byte, and the same attributes (see
    :func:`artifact_contents`)."""
    ca, cb = artifact_contents(a, a_folder, skip), artifact_contents(b, b_folder, skip)
    assert sorted(ca) == sorted(cb), (sorted(set(ca) ^ set(cb)))
    differ = [k for k in ca if ca[k] != cb[k]]
    assert not differ, f"{b} differs from {a} in {differ}"


def config_of(path: Path) -> dict:
    """An artifact's stored config."""
    with h5py.File(path, "r") as fh:
        return json.loads(fh.attrs["config"])


def read_id(path: Path) -> str:
    """An artifact's id (a resumed partial file keeps its id; one started again gets another)."""
    with h5py.File(path, "r") as fh:
        return _plain(fh.attrs["id"])


def agent_weights(path: Path) -> dict[str, bytes]:
    """Every seed's (and best snapshot's) network weights and optimiser state in an ``agent``
    artifact, by name: what must be the same bits after a kill and resume. (The stored model
    is an SB3 zip, whose bytes also hold clocks.)"""
    import torch

    from retinakit.agent.artifact import model_from_bytes

    weights: dict[str, bytes] = {}
    with h5py.File(path, "r") as fh:
        models = {}
        fh.visititems(lambda name, obj: models.__setitem__(name, obj[()])
                      if isinstance(obj, h5py.Dataset) and name.endswith("/model") else None)
    for name, data in sorted(models.items()):
        model = model_from_bytes(data)
        state = {"policy": model.policy.state_dict(),
                 "actor_optimizer": model.actor.optimizer.state_dict(),
                 "critic_optimizer": model.critic.optimizer.state_dict()}
        flat: dict[str, bytes] = {}

        def walk(prefix: str, value, flat=flat) -> None:
            if isinstance(value, dict):
                for k, v in value.items():
                    walk(f"{prefix}/{k}", v, flat)
            elif isinstance(value, (list, tuple)):
                for i, v in enumerate(value):
                    walk(f"{prefix}/{i}", v, flat)
            elif isinstance(value, torch.Tensor):
                flat[prefix] = value.detach().cpu().numpy().tobytes()
            else:
                flat[prefix] = repr(value).encode()

        walk(name, state)
        weights.update(flat)
        weights[f"{name}@num_timesteps"] = str(model.num_timesteps).encode()
        weights[f"{name}@n_updates"] = str(model._n_updates).encode()
    return weights
