"""The one place that writes and reads retinakit's versioned HDF5 artifacts.

Every artifact is an HDF5 file whose root attributes follow one contract (see docs/design.md):
``format`` ("retinakit"), ``kind``, ``schema_version``, ``id``, ``created_utc``, ``config``
(JSON), ``software`` (JSON), ``parents`` (JSON list of ``{kind, id, path, sha256}``) and ``seed``.

Writing goes through :class:`ArtifactWriter`, which builds the file under a ``.partial`` name in
the same folder and renames it into place only when the stage finished, so a crash never leaves
a half-written file that looks whole. Long stages open it with ``resumable=True``: the partial
file survives an interruption and ``resume=True`` continues it.

Surviving SIGKILL at any moment: a new partial file is flushed as soon as its root attributes
are set, and a resumable stage calls :func:`checkpoint` (attributes such as ``rows_done``, then
a flush) once its layout is made and after every block, so the file on disk always holds the
state of its last checkpoint plus, at worst, writes past it, which resuming cuts off. A partial
file that still cannot be resumed (killed before its first checkpoint, or in the middle of
writing HDF5's metadata: it does not open, or its stage's ``check`` finds rows missing) is
started again with a one-line warning on stderr, so ``--resume`` always finishes the job with
the contents of an uninterrupted run.

Reading goes through :func:`open_artifact` / :func:`read_info`, which check format, kind and
schema version and raise :class:`~retinakit.errors.ArtifactError` with one clear line otherwise.

Large arrays are stored as row datasets (``create_rows``) that grow by ``append_rows`` and are
read back block by block with ``iter_rows``: no stage needs a whole dataset in memory.
"""

from __future__ import annotations

import functools
import hashlib
import json
import math
import os
import platform
import shutil
import signal
import subprocess
import sys
import uuid
import zlib
from collections.abc import Callable, Iterable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from datetime import datetime, timezone
from enum import Enum
from importlib import metadata
from pathlib import Path
from typing import Any

import h5py
import numpy as np

try:  # optional speed-up of compress_row (a dependency; zlib where its wheel is missing)
    from isal import isal_zlib as _isal_zlib
except ImportError:  # pragma: no cover - depends on the platform
    _isal_zlib = None

from retinakit.config import config_to_dict
from retinakit.errors import ArtifactError, ConfigError, RetinakitError
from retinakit.integrity import (
    reading,
    seal,
    unseal,
    value_bytes,
    with_fletcher32,
    without_fletcher32,
)

FORMAT = "retinakit"

#: Current schema version of each artifact kind. Bump a kind's version when its layout changes
#: incompatibly; readers refuse files newer than they know.
SCHEMA_VERSIONS: dict[str, int] = {
    "images": 2,  # 2: labels/action and labels/reward (collect)
    "cortical": 1,
    "retina": 1,
    "vision_model": 1,
    "agent": 2,  # 2: inference-only files (agents/seed_S/actor, training_state False)
    "evaluation": 1,
}

#: Default lossless compression of row datasets. gzip is readable by every HDF5 tool; level 1
#: keeps the writer ahead of the renderer (see ``retinakit bench artifacts``).
DEFAULT_COMPRESSION = "gzip"
DEFAULT_COMPRESSION_LEVEL = 1

_PACKAGES = ("retinakit", "torch", "pybullet", "numpy", "h5py", "stable-baselines3", "gymnasium")


@dataclass(frozen=True)
class ArtifactInfo:
    """The root attributes of an artifact, decoded."""

    path: Path
    kind: str
    schema_version: int
    id: str
    created_utc: str
    config: dict[str, Any]
    software: dict[str, Any]
    parents: list[dict[str, Any]]
    seed: int | None
    complete: bool = True
    attrs: dict[str, Any] = field(default_factory=dict)


# --------------------------------------------------------------------------------------------
# Provenance
# --------------------------------------------------------------------------------------------


@functools.lru_cache(maxsize=1)
def _git_commit() -> str | None:
    here = Path(__file__).resolve().parent
    try:
        out = subprocess.run(
            ["git", "-C", str(here), "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            timeout=5,
            check=True,
        )
        commit = out.stdout.strip()
        dirty = subprocess.run(
            ["git", "-C", str(here), "status", "--porcelain", "--untracked-files=no"],
            capture_output=True,
            text=True,
            timeout=5,
            check=True,
        ).stdout.strip()
        return commit + ("-dirty" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        return None


@functools.lru_cache(maxsize=1)
def software_versions() -> dict[str, str | None]:
    """Versions of Python and the packages that shape an artifact's contents, and the git commit.

    Read from package metadata, so it does not import torch or pybullet.
    """
    versions: dict[str, str | None] = {"python": platform.python_version()}
    for name in _PACKAGES:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = None
    versions["git_commit"] = _git_commit()
    versions["platform"] = platform.platform()
    return versions


def file_sha256(path: str | os.PathLike) -> str:
    """SHA-256 of a file, read in 1 MiB blocks."""
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def copy_compressed(node: h5py.Group | h5py.Dataset, parent: h5py.Group, name: str) -> None:
    """Copy ``node`` (a group, recursively, or a dataset) with its attributes under ``parent``,
    gzip-compressing (losslessly: byte shuffle + gzip 9) the datasets stored without a filter:
    the zoo's copies of split indices, histories and weights shrink, their values the same."""
    if isinstance(node, h5py.Dataset):
        if node.compression is None and node.shape and node.nbytes > 4096:
            out = parent.create_dataset(name, data=node[()], compression="gzip",
                                        compression_opts=9, shuffle=True)
        else:
            node.parent.copy(node, parent, name=name)
            return
    else:
        out = parent.create_group(name)
        for child in node:
            copy_compressed(node[child], out, child)
    for key, value in node.attrs.items():
        out.attrs[key] = value


#: Rows per read of :func:`content_digest` (bounded memory whatever the dataset's size).
_DIGEST_BLOCK_ROWS = 1024


def content_digest(path: str | os.PathLike) -> str:
    """SHA-256 of an artifact's contents: every dataset's name, dtype, shape and decompressed
    values, in name order; no attributes. Why: an artifact rebuilt from the same config and seed
    (e.g. on a new machine) has a new ``id``, ``created_utc`` and ``software`` and so another
    :func:`file_sha256`, but the same content digest, which lets a training resume on it."""
    digest = hashlib.sha256()
    with _open_h5(Path(path), "a retinakit artifact") as fh:
        names: list[str] = []
        fh.visititems(lambda name, obj: names.append(name) if isinstance(obj, h5py.Dataset)
                      else None)
        for name in sorted(names):
            ds = fh[name]
            digest.update(f"{name}\0{ds.dtype.str}\0{ds.shape}\0".encode())
            blocks = ([ds[()]] if ds.shape == () else
                      (ds[i:i + _DIGEST_BLOCK_ROWS] for i in range(0, ds.shape[0],
                                                                   _DIGEST_BLOCK_ROWS)))
            for block in blocks:
                digest.update(value_bytes(np.asarray(block)))
    return digest.hexdigest()


def parent_record(path: str | os.PathLike) -> dict[str, str]:
    """The ``parents`` entry of an input artifact: its kind, id, path and sha256."""
    info = read_info(path)
    return {
        "kind": info.kind,
        "id": info.id,
        "path": str(Path(path).resolve()),
        "sha256": file_sha256(path),
    }


def parent_id(parents: Iterable[dict[str, Any]], kind: str) -> str | None:
    """Id of the first record of ``kind`` in ``parents`` (e.g. the retina of a cortical file),
    None when there is none."""
    return next((str(p.get("id")) for p in parents if p.get("kind") == kind), None)


def locate_parent(record: dict[str, Any], near: str | os.PathLike) -> Path | None:
    """Where a parent artifact is now: its recorded path when that file exists, else a file of
    the same name and id in the folder ``near`` (a run folder moved or copied as a whole);
    None when neither is there."""
    recorded = Path(str(record.get("path", "")))
    if recorded.is_file():
        return recorded
    moved = Path(near) / recorded.name
    if recorded.name and moved.is_file():
        try:
            if read_info(moved).id == record.get("id"):
                return moved
        except RetinakitError:
            pass
    return None


# --------------------------------------------------------------------------------------------
# Reading
# --------------------------------------------------------------------------------------------


def _expected_text(kind: str | Iterable[str] | None) -> str:
    if kind is None:
        return "a retinakit artifact"
    if isinstance(kind, str):
        return f"a retinakit '{kind}' artifact"
    return "a retinakit " + " or ".join(f"'{k}'" for k in kind) + " artifact"


#: How a file another process holds open for writing fails to open (HDF5's file lock).
_LOCKED = "unable to lock file"


def _open_h5(path: Path, expected: str, mode: str = "r", snapshot: bool = False) -> h5py.File:
    """``snapshot``: read without HDF5's file lock, so a file another process is writing opens
    as its last flush left it (for looking only: what is read may be mid-change)."""
    if not path.exists():
        raise ArtifactError(f"{path}: no such file (expected {expected})")
    if path.is_dir():
        raise ArtifactError(f"{path}: is a folder (expected {expected})")
    if not h5py.is_hdf5(str(path)):
        raise ArtifactError(f"{path}: not an HDF5 file (expected {expected})")
    try:
        return h5py.File(path, mode, locking=False) if snapshot else h5py.File(path, mode)
    except OSError as exc:
        if _LOCKED in str(exc):
            raise ArtifactError(
                f"{path}: is open for writing in another process (a run still going?); wait "
                "for it or stop it (`retinakit inspect` shows it as its last checkpoint left it)"
            ) from None
        reason = str(exc).split("(")[-1].rstrip(")") if "(" in str(exc) else str(exc)
        raise ArtifactError(
            f"{path}: truncated or corrupt HDF5 file ({reason}) (expected {expected})"
        ) from None


def _decode_json(path: Path, attrs: h5py.AttributeManager, name: str, default: Any) -> Any:
    if name not in attrs:
        return default
    raw = attrs[name]
    if isinstance(raw, bytes):
        raw = raw.decode()
    try:
        return json.loads(raw)
    except (TypeError, json.JSONDecodeError):
        raise ArtifactError(f"{path}: attribute '{name}' is not valid JSON") from None


def _plain(value: Any) -> Any:
    """An HDF5 attribute value as plain Python (scalars, lists, str)."""
    if isinstance(value, np.ndarray):
        return value.item() if value.size == 1 and value.ndim == 0 else value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, bytes):
        return value.decode()
    return value


def _info_from_file(path: Path, fh: h5py.File, kind: str | Iterable[str] | None) -> ArtifactInfo:
    expected = _expected_text(kind)
    attrs = fh.attrs
    found_format = attrs.get("format")
    if isinstance(found_format, bytes):
        found_format = found_format.decode()
    if found_format != FORMAT:
        found = "no 'format' attribute" if found_format is None else f"format {found_format!r}"
        raise ArtifactError(
            f"{path}: not a retinakit artifact (expected {expected}, found {found})"
        )
    found_kind = str(attrs.get("kind", ""))
    kinds = None if kind is None else ({kind} if isinstance(kind, str) else set(kind))
    if kinds is not None and found_kind not in kinds:
        raise ArtifactError(
            f"{path}: wrong kind of artifact (expected {expected}, found '{found_kind}')"
        )
    if found_kind not in SCHEMA_VERSIONS:
        raise ArtifactError(f"{path}: unknown artifact kind '{found_kind}' (expected {expected})")
    version = int(attrs.get("schema_version", -1))
    supported = SCHEMA_VERSIONS[found_kind]
    if version > supported:
        raise ArtifactError(
            f"{path}: '{found_kind}' schema version {version} is newer than this retinakit "
            f"supports ({supported}); upgrade retinakit"
        )
    if version < 1:
        raise ArtifactError(f"{path}: invalid schema version {version} for '{found_kind}'")
    seed = attrs.get("seed", -1)
    other = {
        k: _plain(v)
        for k, v in attrs.items()
        if k
        not in {
            "format",
            "kind",
            "schema_version",
            "id",
            "created_utc",
            "config",
            "software",
            "parents",
            "seed",
            "complete",
        }
    }
    return ArtifactInfo(
        path=path,
        kind=found_kind,
        schema_version=version,
        id=str(attrs.get("id", "")),
        created_utc=str(attrs.get("created_utc", "")),
        config=_decode_json(path, attrs, "config", {}),
        software=_decode_json(path, attrs, "software", {}),
        parents=_decode_json(path, attrs, "parents", []),
        seed=None if int(seed) < 0 else int(seed),
        complete=bool(attrs.get("complete", True)),
        attrs=other,
    )


def read_info(path: str | os.PathLike, kind: str | Iterable[str] | None = None) -> ArtifactInfo:
    """Validate an artifact and return its root attributes.

    Raises ArtifactError (one line: file, expected, found) for a missing file, a file that is
    not HDF5, a truncated file, a plain HDF5 file, another kind or a newer schema.
    """
    path = Path(path)
    with _open_h5(path, _expected_text(kind)) as fh:
        return _info_from_file(path, fh, kind)


@contextmanager
def open_artifact(
    path: str | os.PathLike, kind: str | Iterable[str] | None = None, snapshot: bool = False
) -> Iterator[h5py.File]:
    """Open an artifact read-only after validating it (see :func:`read_info`); ``snapshot``:
    also when another process is writing it (see :func:`is_being_written`), as its last flush
    left it: for looking at a run in progress, not for computing from."""
    path = Path(path)
    fh = _open_h5(path, _expected_text(kind), snapshot=snapshot)
    try:
        _info_from_file(path, fh, kind)
        yield fh
    finally:
        fh.close()


def is_being_written(path: str | os.PathLike) -> bool:
    """Whether another process holds the HDF5 file open for writing (its file lock is taken)."""
    try:
        h5py.File(path, "r").close()
    except OSError as exc:
        return _LOCKED in str(exc)
    return False


def info_of(fh: h5py.File) -> ArtifactInfo:
    """The root attributes of an artifact opened with :func:`open_artifact`."""
    return _info_from_file(Path(fh.filename), fh, None)


def require_dataset(fh: h5py.Group, name: str) -> h5py.Dataset:
    """A dataset of an open artifact (or of a group in it), or a one-line error naming what is
    missing."""
    if name not in fh or not isinstance(fh[name], h5py.Dataset):
        where = fh.file.filename + ("" if fh.name == "/" else f":{fh.name}")
        raise ArtifactError(f"{where}: missing dataset '{name}' (file is incomplete or damaged)")
    return fh[name]


# --------------------------------------------------------------------------------------------
# Writing
# --------------------------------------------------------------------------------------------


def partial_path_for(path: str | os.PathLike) -> Path:
    """Where an artifact is built before it is renamed into place."""
    path = Path(path)
    return path.with_name(path.name + ".partial")


# --------------------------------------------------------------------------------------------
# What a stage does with an output that exists already
# --------------------------------------------------------------------------------------------


class OnExisting(str, Enum):
    """What a stage does when its output, or the partial file of an earlier run, exists.

    ``refuse`` (the default) stops with one line saying what is there and which flag applies;
    ``resume`` finishes a partial file (a finished output with the same options is kept as it
    is); ``restart`` discards a partial file and starts again (a finished output still needs
    ``force``); ``force`` replaces whatever is there (the finished file stays in place until
    the new one is complete). The CLI's ``--resume``/``--restart``/``--force``.
    """

    REFUSE = "refuse"
    RESUME = "resume"
    RESTART = "restart"
    FORCE = "force"


def on_existing_of(on_existing: OnExisting | str | None = None, resume: bool = False,
                   restart: bool = False, force: bool = False) -> OnExisting:
    """The policy of a stage's arguments: ``on_existing`` if given, else the one flag set
    (``--resume``, ``--restart``, ``--force``; more than one is a ConfigError), else refuse."""
    flags = [name for name, on in (("resume", resume), ("restart", restart), ("force", force))
             if on]
    if len(flags) > 1:
        raise ConfigError("--" + " and --".join(flags) + ": give one of them (--resume "
                          "finishes a partial file, --restart discards it, --force replaces "
                          "a finished output)")
    if on_existing is not None:
        chosen = OnExisting(on_existing)
        if flags and chosen.value != flags[0]:
            raise ConfigError(f"on_existing {chosen.value!r} and --{flags[0]} disagree")
        return chosen
    return OnExisting(flags[0]) if flags else OnExisting.REFUSE


#: What the rows of each kind's row artifact are called in messages.
_ROW_NAMES = {"images": "images", "cortical": "cortical images"}


def progress_text(attrs: Any, config: dict[str, Any] | None = None,
                  kind: str | None = None) -> str:
    """How far a (partial or finished) artifact got, from its root attributes: "250 of 1000
    images", "3 of 10 epochs and 40 batches of epoch 4", or "" when it records neither."""
    config = config or {}
    if "epochs_done" in attrs:
        done = int(attrs["epochs_done"])
        total = config.get("epochs")
        text = f"{done} of {total} epochs" if total is not None else f"{done} epochs"
        batches = int(attrs.get("batches_done", 0))
        if batches:
            text += f" and {batches} batches of epoch {done + 1}"
        return text
    if "rows_done" in attrs:
        done = int(attrs["rows_done"])
        total = config.get("n")
        unit = _ROW_NAMES.get(kind or "", "rows")
        return f"{done} of {total} {unit}" if total is not None else f"{done} {unit}"
    return ""


def _read_progress(path: Path, total: int | None = None) -> tuple[str | None, str, str | None]:
    """(kind, progress text, id) of an artifact or partial file (``total``: its rows when done,
    where its config does not say); what cannot be read is left out (a damaged partial file
    still gets a message)."""
    try:
        with h5py.File(path, "r") as fh:
            kind = fh.attrs.get("kind")
            kind = kind.decode() if isinstance(kind, bytes) else kind
            try:
                config = json.loads(fh.attrs.get("config", "{}"))
            except (TypeError, ValueError):
                config = {}
            ident = fh.attrs.get("id")
            config = config if isinstance(config, dict) else {}
            if total is not None:
                config = {**config, "n": total}
            return (None if kind is None else str(kind),
                    progress_text(fh.attrs, config, None if kind is None else str(kind)),
                    None if ident is None else str(ident))
    except (OSError, KeyError, RuntimeError):
        return None, "", None


def describe_partial(partial: str | os.PathLike, total: int | None = None) -> str:
    """What a partial file holds, for a message: "holds 250 of 1000 images" (``total``: the
    rows of the finished file, where its config does not say, as convert's)."""
    _, progress, _ = _read_progress(Path(partial), total)
    return f"holds {progress}" if progress else "holds an unfinished run"


def describe_finished(path: str | os.PathLike) -> str:
    """What a finished artifact is, for a message: "(images, 1000 of 1000 images, id ab12)"."""
    kind, progress, ident = _read_progress(Path(path))
    parts = [p for p in (kind, progress, None if ident is None else f"id {ident}") if p]
    return f"({', '.join(parts)})" if parts else "(not a retinakit artifact)"


def _remove(path: Path) -> None:
    if path.is_dir():
        shutil.rmtree(path)
    else:
        path.unlink(missing_ok=True)


def guard_output(
    path: str | os.PathLike,
    on_existing: OnExisting | str,
    *,
    resumable: bool = False,
    partial: str | os.PathLike | None = None,
    partial_holds: Callable[[Path], str] | None = None,
) -> None:
    """Apply ``on_existing`` before a stage writes ``path``: raise ArtifactError (one line:
    what exists, what would be lost, which flag applies) or remove what may go.

    ``partial``: where an interrupted run of a ``resumable`` stage left its work (default
    ``<path>.partial``; train-agent's is a checkpoint folder), described by ``partial_holds``
    (default :func:`describe_partial`). A stage calls it before its work starts, so a refusal
    costs nothing; :class:`ArtifactWriter` calls it again (then a no-op). Under ``resume`` a
    finished ``path`` without a partial file is the stage's to judge (:func:`finished_run`).
    """
    mode = OnExisting(on_existing)
    path = Path(path)
    partial = partial_path_for(path) if partial is None else Path(partial)
    if partial.exists():
        if not resumable:
            # only a killed process leaves one: nothing in it can be continued
            _remove(partial)
        elif mode is OnExisting.REFUSE:
            holds = (partial_holds or describe_partial)(partial)
            raise ArtifactError(f"{partial} {holds}: --resume finishes it, --restart "
                                "discards it")
        elif mode in (OnExisting.RESTART, OnExisting.FORCE):
            holds = (partial_holds or describe_partial)(partial)
            print(f"discarding {partial} (it {holds}): --{mode.value}", file=sys.stderr,
                  flush=True)
            _remove(partial)
    if path.exists() and not path.is_dir() and not partial.exists() \
            and mode is not OnExisting.FORCE:
        what = describe_finished(path)
        if mode is OnExisting.RESUME:
            raise ArtifactError(f"{path} exists {what} and holds no run to resume: --force "
                                "replaces it")
        raise ArtifactError(f"{path} exists {what}: --force replaces it")


def config_differences(found: Any, config: Any, skip: Iterable[str] = ()) -> list[str]:
    """Each key on which a stored config and ``config`` differ, as "key: old -> new" (nested
    keys dotted, a missing key "(absent)"); the top-level keys in ``skip`` are not compared."""
    skip = set(skip)

    def flat(value: Any, prefix: str = "") -> dict[str, Any]:
        if isinstance(value, dict):
            out: dict[str, Any] = {}
            for key, item in value.items():
                if not prefix and key in skip:
                    continue
                out.update(flat(item, f"{prefix}{key}."))
            return out if out or not prefix else {prefix[:-1]: {}}
        return {prefix[:-1]: value}

    old = flat(json.loads(json.dumps(config_to_dict(found) if found is not None else {})))
    new = flat(json.loads(json.dumps(config_to_dict(config))))
    absent = object()
    text = (lambda v: "(absent)" if v is absent else json.dumps(v))  # noqa: E731
    return [f"{key}: {text(old.get(key, absent))} -> {text(new.get(key, absent))}"
            for key in sorted({*old, *new}) if old.get(key, absent) != new.get(key, absent)]


def differences_text(found: Any, config: Any, skip: Iterable[str] = ()) -> str:
    """:func:`config_differences` joined for a one-line message."""
    return "; ".join(config_differences(found, config, skip)) or "no option differs"


def finished_run(path: str | os.PathLike, kind: str, config: Any,
                 may_change: Iterable[str] = (),
                 parents: Iterable[dict[str, Any]] | None = None) -> bool:
    """Under ``--resume``: whether ``path`` is a finished run of ``config`` (True: the stage
    keeps it as it is); ConfigError naming each option that differs when it was made with
    others, or the input that is another file now (``parents``: the run's, compared by id);
    False when it does not exist or a partial file is there to resume."""
    path = Path(path)
    if not path.is_file() or partial_path_for(path).exists():
        return False
    info = read_info(path, kind)
    if not info.complete:
        return False
    skip = (*RUN_ONLY_KEYS, *may_change)
    if not same_config(info.config, config, may_change):
        raise ConfigError(f"{path}: is finished and was made with other options "
                          f"({differences_text(info.config, config, skip)}): rerun with "
                          "those, or --force to replace it")
    if parents is not None:
        before = {(p.get("kind"), p.get("path")): p.get("id") for p in info.parents}
        for record in parents:
            old = before.get((record.get("kind"), record.get("path")), record.get("id"))
            if old != record.get("id"):
                raise ConfigError(f"{path}: is finished and was made from another "
                                  f"{record.get('kind')} {record.get('path')} (id {old}, now "
                                  f"{record.get('id')}): --force replaces it")
    print(f"{path}: finished already {describe_finished(path)}; nothing to resume",
          file=sys.stderr, flush=True)
    return True


#: Tests only: "EVENT:N" makes the process SIGKILL itself the N-th time it reaches
#: :func:`kill_point` ``(EVENT)`` (tests/kill_harness.py: a kill at a known moment of a stage).
KILL_AT_ENV = "RETINAKIT_TEST_KILL_AT"
_kill_counts: dict[str, int] = {}


def kill_point(event: str) -> None:
    """Test-only fault injection: SIGKILL this process here when :data:`KILL_AT_ENV` names
    ``event`` and this is its N-th arrival; nothing otherwise (one dictionary look-up).

    Events: ``partial-created`` (a new partial file opened, nothing flushed yet),
    ``checkpoint`` (a block written, its :func:`checkpoint` not yet flushed), ``rename`` (a
    finished file closed, not yet renamed into place), ``agent-checkpoint`` (train-agent's
    checkpoint folder moved aside, the new one not yet in its place), ``train-step`` (train-agent:
    an environment step taken)."""
    spec = os.environ.get(KILL_AT_ENV)
    if not spec:
        return
    name, _, nth = spec.rpartition(":")
    if name != event:
        return
    _kill_counts[event] = _kill_counts.get(event, 0) + 1
    if nth.isdigit() and _kill_counts[event] == int(nth):
        os.kill(os.getpid(), signal.SIGKILL)


#: Root attribute counting a partial file's checkpoints (see :func:`checkpoint`).
CHECKPOINTS_ATTR = "checkpoints_done"


def checkpoint(fh: h5py.File, **attrs: Any) -> None:
    """Make what a resumable stage wrote so far durable: set ``attrs`` (e.g. ``rows_done=n``),
    count the checkpoint and flush. Call it once the layout is made and after every block; a
    partial file killed before its first checkpoint is started again on resume."""
    kill_point("checkpoint")
    for key, value in attrs.items():
        fh.attrs[key] = value
    fh.attrs[CHECKPOINTS_ATTR] = int(fh.attrs.get(CHECKPOINTS_ATTR, 0)) + 1
    fh.flush()


def rows_intact(fh: h5py.File, names: Iterable[str], done: int) -> str | None:
    """Why the row datasets ``names`` of a partial file do not hold their first ``done`` rows
    (missing, too short, chunks missing from the index, last row unreadable), or None when they
    do. The ``check`` of a resumable stage (:class:`ArtifactWriter`)."""
    for name in names:
        if name not in fh or not isinstance(fh[name], h5py.Dataset):
            return f"dataset '{name}' is missing"
        ds = fh[name]
        if ds.shape[0] < done:
            return f"'{name}' has {ds.shape[0]} rows, {done} were checkpointed"
        if done == 0:
            continue
        if ds.chunks is not None:
            needed = math.ceil(done / ds.chunks[0])
            found = _chunks_before(ds, done)
            if found < needed:
                return f"'{name}' indexes {found} of the {needed} chunks of its first {done} rows"
        try:
            ds[done - 1]
        except Exception as exc:  # noqa: BLE001 - any HDF5/filter error means damage
            return f"'{name}' row {done - 1} is unreadable ({type(exc).__name__})"
    return None


def _chunks_before(ds: h5py.Dataset, rows: int) -> int:
    """Number of allocated chunks of ``ds`` that start before row ``rows``."""
    count = 0

    def visit(info: Any) -> None:
        nonlocal count
        if info.chunk_offset[0] < rows:
            count += 1

    try:
        ds.id.chunk_iter(visit)
    except AttributeError:  # pragma: no cover - h5py/HDF5 without chunk_iter
        return int(ds.id.get_num_chunks())
    return count


#: Config keys that say how a run was executed, not what it computed (``backend``: local
#: processes or a Ray cluster): stored, but a partial file started with other values is resumed
#: (its config then records the run that finished it).
RUN_ONLY_KEYS = ("backend",)


def same_config(found: Any, config: Any, may_differ: Iterable[str] = ()) -> bool:
    """Whether a stored config and ``config`` describe the same computation (JSON round trip,
    :data:`RUN_ONLY_KEYS` and the keys in ``may_differ`` aside)."""
    skip = {*RUN_ONLY_KEYS, *may_differ}

    def strip(value: Any) -> Any:
        value = json.loads(json.dumps(config_to_dict(value)))
        return {k: v for k, v in value.items() if k not in skip}

    return isinstance(found, dict) and strip(found) == strip(config)


#: Root attribute: the software (as :func:`software_versions`, with "utc") of each resume that
#: ran other code than the file was started with; ``software`` stays the start's.
RESUMED_SOFTWARE_ATTR = "resumed_software"


def _note_resumed_software(fh: h5py.File) -> None:
    """Record the software of a resume when it is not the one the file was started with, so an
    artifact made by two versions of the code says so."""
    now = software_versions()
    started = json.loads(fh.attrs.get("software", "{}"))
    before = json.loads(fh.attrs.get(RESUMED_SOFTWARE_ATTR, "[]"))
    last = {k: v for k, v in (before[-1] if before else started).items() if k != "utc"}
    if now != last:
        stamp = datetime.now(timezone.utc).isoformat(timespec="seconds")
        fh.attrs[RESUMED_SOFTWARE_ATTR] = json.dumps([*before, {"utc": stamp, **now}],
                                                     sort_keys=True)


class ArtifactWriter:
    """Create an artifact atomically.

    ``with ArtifactWriter(out, "images", config=cfg, seed=0, parents=[...]) as writer:``
    gives ``writer.file`` (an open h5py.File with the root attributes set). When the block ends
    normally the file is marked complete, closed and renamed to ``out``. When it raises, the
    partial file is deleted, unless ``resumable=True``: then it is kept (flushed) so that a
    later ``ArtifactWriter(..., resume=True)`` reopens it and ``writer.resumed`` is True. A
    resumed file must have been started with the same kind and config, or ConfigError is raised.

    ``resume_may_change``: config keys a resumed run may give other values (say, how many
    epochs it runs in all, when the epochs before do not depend on it); the file's config then
    records the new values.

    ``on_existing`` (:class:`OnExisting`; ``resume=True`` is ``resume``): what happens when
    ``out`` or its partial file exists (:func:`guard_output`): by default the writer refuses,
    naming what is there and the flag that applies. A resumed file is announced on stderr
    ("resuming X: 250 of 1000 images done") unless ``announce_resume=False`` (a stage that says
    more itself); ``rows_total``: the rows the finished file will hold, for that line, where the
    config does not say (``n``).

    A partial file that cannot be resumed (it does not open as HDF5, its root attributes are
    unreadable, it was killed before its first :func:`checkpoint`, or ``check(file)`` returns a
    reason, e.g. :func:`rows_intact`'s) is deleted and started again with a one-line warning on
    stderr; ``writer.restarted`` then holds the reason.
    """

    def __init__(
        self,
        path: str | os.PathLike,
        kind: str,
        *,
        config: Any,
        seed: int | None = None,
        parents: Iterable[dict[str, str]] = (),
        resumable: bool = False,
        resume: bool = False,
        check: Callable[[h5py.File], str | None] | None = None,
        resume_may_change: Iterable[str] = (),
        on_existing: OnExisting | str | None = None,
        announce_resume: bool = True,
        rows_total: int | None = None,
    ) -> None:
        if kind not in SCHEMA_VERSIONS:
            raise ValueError(f"unknown artifact kind {kind!r}")
        self.path = Path(path)
        self.kind = kind
        self.config = config_to_dict(config)
        self.seed = seed
        self.parents = list(parents)
        self.resumable = resumable
        self.on_existing = on_existing_of(on_existing, resume=resume and on_existing is None)
        self.resume = self.on_existing is OnExisting.RESUME
        self.announce_resume = announce_resume
        self.rows_total = rows_total
        self.check = check
        self.resume_may_change = tuple(resume_may_change)
        self.partial_path = partial_path_for(self.path)
        self.resumed = False
        self.restarted: str | None = None
        self.file: h5py.File | None = None

    def __enter__(self) -> ArtifactWriter:
        folder = self.path.parent
        try:
            folder.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise ArtifactError(
                f"{self.path}: cannot create folder {folder} ({exc.strerror})"
            ) from None
        if not os.access(folder, os.W_OK):
            raise ArtifactError(f"{self.path}: folder {folder} is not writable")
        guard_output(self.path, self.on_existing, resumable=self.resumable)
        if self.resume and self.partial_path.exists():
            self.file = self._reopen_partial()
            self.resumed = self.file is not None
        if self.file is None:
            try:
                self.file = h5py.File(self.partial_path, "w")
            except OSError as exc:
                raise ArtifactError(f"{self.path}: cannot write ({exc})") from None
            kill_point("partial-created")
            self._write_root_attributes(self.file)
            if self.resumable:
                self.file.attrs[CHECKPOINTS_ATTR] = 0
            self.file.flush()  # a valid (empty) HDF5 file on disk from the start
        return self

    def _reopen_partial(self) -> h5py.File | None:
        """The partial file opened for appending, or None (after a warning) when it is damaged
        and must be started again."""
        try:
            fh = h5py.File(self.partial_path, "a")
        except OSError as exc:
            return self._restart(f"it does not open as HDF5 ({_short_reason(exc)})")
        try:
            found_kind = fh.attrs.get("kind")
            found_config = _decode_json(self.partial_path, fh.attrs, "config", None)
            checkpoints = fh.attrs.get(CHECKPOINTS_ATTR)
            if isinstance(found_kind, bytes):
                found_kind = found_kind.decode()
        except (OSError, KeyError, RuntimeError, ArtifactError) as exc:
            fh.close()
            return self._restart(f"its root attributes are unreadable ({_short_reason(exc)})")
        if found_kind is None or found_config is None:
            fh.close()
            return self._restart("its root attributes are missing")
        if found_kind != self.kind or not same_config(found_config, self.config,
                                                      self.resume_may_change):
            fh.close()
            if found_kind != self.kind:
                raise ConfigError(f"{self.partial_path}: is a {found_kind} file, this stage "
                                  f"writes {self.kind}: --restart discards it")
            skip = (*RUN_ONLY_KEYS, *self.resume_may_change)
            raise ConfigError(
                f"{self.partial_path}: was started with other options "
                f"({differences_text(found_config, self.config, skip)}): rerun with those, or "
                "--restart to discard it"
            )
        if checkpoints is not None and int(checkpoints) == 0:
            fh.close()
            return self._restart("it was stopped before its first checkpoint")
        reason = None
        if self.check is not None:
            try:
                reason = self.check(fh)
            except Exception as exc:  # noqa: BLE001 - a damaged file fails in many ways
                reason = f"{type(exc).__name__}: {_short_reason(exc)}"
        if reason is not None:
            fh.close()
            return self._restart(reason)
        if found_config != json.loads(json.dumps(self.config)):  # e.g. on another backend
            fh.attrs["config"] = json.dumps(self.config, sort_keys=True)
        _note_resumed_software(fh)
        if self.announce_resume:
            config = self.config if self.rows_total is None else {**self.config,
                                                                  "n": self.rows_total}
            done = progress_text(fh.attrs, config, self.kind)
            print(f"resuming {self.partial_path}" + (f": {done} done" if done else ""),
                  file=sys.stderr, flush=True)
        return fh

    def _restart(self, reason: str) -> None:
        self.restarted = reason
        print(f"warning: {self.partial_path}: cannot be resumed ({reason}); starting again",
              file=sys.stderr, flush=True)
        self.partial_path.unlink()
        return None

    def _write_root_attributes(self, fh: h5py.File) -> None:
        fh.attrs["format"] = FORMAT
        fh.attrs["kind"] = self.kind
        fh.attrs["schema_version"] = SCHEMA_VERSIONS[self.kind]
        fh.attrs["id"] = uuid.uuid4().hex[:16]
        fh.attrs["created_utc"] = datetime.now(timezone.utc).isoformat(timespec="seconds")
        fh.attrs["config"] = json.dumps(self.config, sort_keys=True)
        fh.attrs["software"] = json.dumps(software_versions(), sort_keys=True)
        fh.attrs["parents"] = json.dumps(self.parents)
        fh.attrs["seed"] = -1 if self.seed is None else int(self.seed)
        fh.attrs["complete"] = False

    def __exit__(self, exc_type, exc, tb) -> None:
        assert self.file is not None
        if exc_type is None:
            self.file.attrs["complete"] = True
            seal(self.file)  # the datasets' checksums, as they end (retinakit.integrity)
            if CHECKPOINTS_ATTR in self.file.attrs:  # bookkeeping of the partial file only
                del self.file.attrs[CHECKPOINTS_ATTR]
            unused = self.resumable and _mostly_unused(self.file)
            self.file.close()
            if unused:
                compact_file(self.partial_path)
            kill_point("rename")
            os.replace(self.partial_path, self.path)  # atomic: the partial or the finished file
            return
        try:
            if self.file.id.valid:
                self.file.flush()
                self.file.close()
        finally:
            if not self.resumable and self.partial_path.exists():
                self.partial_path.unlink()


#: A resumable file's finished form is rewritten without its free space (the rows it kept
#: while running and deleted at the end, e.g. an evaluation's per-episode records) when HDF5,
#: which never shrinks a file, holds at least this much of it unused.
COMPACT_MIN_FREE_BYTES = 64 * 1024


def _mostly_unused(fh: h5py.File) -> bool:
    """Whether the open file is at least :data:`COMPACT_MIN_FREE_BYTES` and twice larger than
    what its datasets store (HDF5 does not track space freed in an earlier session)."""
    stored: list[int] = []
    fh.visititems(lambda _, obj: stored.append(obj.id.get_storage_size())
                  if isinstance(obj, h5py.Dataset) else None)
    size = fh.id.get_filesize()
    return size - sum(stored) > COMPACT_MIN_FREE_BYTES and size > 2 * sum(stored)


def compact_file(path: str | os.PathLike) -> None:
    """Rewrite the HDF5 file ``path`` in place without its free space: every object copied as it
    is (filters, chunks, checksums and attributes kept, so its contents and id do not change),
    through a sibling file that replaces it atomically."""
    path = Path(path)
    tmp = path.with_name(path.name + ".compact")
    with h5py.File(path, "r") as src, h5py.File(tmp, "w") as dst:
        for key, value in src.attrs.items():
            dst.attrs[key] = value
        for name in src:
            src.copy(src[name], dst, name)
    os.replace(tmp, path)


def finish_rename(path: str | os.PathLike) -> bool:
    """Finish the rename of a partial file that was killed after :class:`ArtifactWriter` had
    closed it as complete and before it was renamed into place: it is then moved to ``path``
    (a stage's resume calls this first, so it finds the finished file). Returns whether it
    was."""
    path = Path(path)
    partial = partial_path_for(path)
    if not partial.is_file():
        return False
    try:
        with h5py.File(partial, "r") as fh:
            complete = bool(fh.attrs.get("complete", False))
    except OSError:
        return False
    if complete:
        os.replace(partial, path)
    return complete


#: Root attribute of an artifact trained on from a finished one: the finished one's id.
EXTENDED_FROM_ATTR = "extended_from"


def reopen_finished(path: str | os.PathLike) -> str:
    """Make a finished resumable artifact a partial one again, so that its run can go on (a
    training to more epochs): it is copied to its partial path, which a resumed
    :class:`ArtifactWriter` then continues; ``path`` stays as it is until that run ends and
    replaces it. The copy gets a new id (its content will change) and records the finished
    one's as ``extended_from``; returns that id."""
    path = Path(path)
    partial = partial_path_for(path)
    shutil.copyfile(path, partial)
    with h5py.File(partial, "a") as fh:
        old_id = str(fh.attrs["id"])
        fh.attrs[EXTENDED_FROM_ATTR] = old_id
        fh.attrs["id"] = uuid.uuid4().hex[:16]
        fh.attrs["complete"] = False
        fh.attrs[CHECKPOINTS_ATTR] = 1  # its last state is whole: resumable
        unseal(fh)  # its content will change; sealed again when that run ends
    return old_id


def _short_reason(exc: BaseException) -> str:
    """The last parenthesised part of an HDF5 error (its cause), else the message."""
    text = str(exc)
    return text.split("(")[-1].rstrip(")") if "(" in text else text


# --------------------------------------------------------------------------------------------
# Streamed row datasets
# --------------------------------------------------------------------------------------------


def create_rows(
    group: h5py.Group,
    name: str,
    row_shape: tuple[int, ...],
    dtype: Any,
    *,
    rows_per_chunk: int | None = None,
    compression: str | None = DEFAULT_COMPRESSION,
    compression_level: int | None = DEFAULT_COMPRESSION_LEVEL,
) -> h5py.Dataset:
    """An empty, growable dataset of rows of ``row_shape``, chunked and losslessly compressed.

    ``rows_per_chunk`` defaults to one row per chunk for rows of 64 KiB or more (images: one
    image per chunk, so reading one decompresses one) and to ~64 KiB chunks for small rows.
    Every chunk carries HDF5's fletcher32 checksum, which HDF5 checks as it reads the chunk
    (:mod:`retinakit.integrity`); an uncompressed chunk so filtered keeps its size and is still
    rewritten in place.
    """
    dtype = np.dtype(dtype)
    row_bytes = int(np.prod(row_shape, dtype=np.int64)) * dtype.itemsize
    if rows_per_chunk is None:
        rows_per_chunk = max(1, min(4096, (1 << 16) // max(row_bytes, 1)))
    options: dict[str, Any] = {}
    if compression is not None:
        options["compression"] = compression
        if compression == "gzip" and compression_level is not None:
            options["compression_opts"] = compression_level
    return group.create_dataset(
        name,
        shape=(0, *row_shape),
        maxshape=(None, *row_shape),
        dtype=dtype,
        chunks=(rows_per_chunk, *row_shape),
        fletcher32=True,
        **options,
    )


def create_images(
    group: h5py.Group, name: str, height: int, width: int, channels: int = 3
) -> h5py.Dataset:
    """An empty, growable uint8 image dataset (N, H, W, C), one image per chunk, compressed."""
    return create_rows(group, name, (height, width, channels), np.uint8, rows_per_chunk=1)


def append_rows(dataset: h5py.Dataset, rows: np.ndarray) -> int:
    """Append rows at the end of a growable dataset; returns its new length."""
    rows = np.asarray(rows, dtype=dataset.dtype)
    if rows.shape[1:] != dataset.shape[1:]:
        raise ValueError(
            f"{dataset.name}: rows of shape {dataset.shape[1:]} expected, got {rows.shape[1:]}"
        )
    start = dataset.shape[0]
    dataset.resize(start + rows.shape[0], axis=0)
    dataset[start:] = rows
    return start + rows.shape[0]


def compress_row(row: np.ndarray, level: int = DEFAULT_COMPRESSION_LEVEL, *,
                 checksum: bool = False) -> bytes:
    """One row as the gzip filter stores a one-row chunk of it (a zlib stream of its bytes).

    Lets worker processes compress images in parallel; the writer then only copies the bytes
    with :func:`append_compressed_rows`. Reading gives back exactly ``row``. Uses ISA-L's
    deflate when the ``isal`` package is installed (same stream format, ~2x faster than zlib on
    camera frames, levels 0-3), else zlib. ``checksum``: with the fletcher32 that
    :func:`create_rows` datasets store after it (``append_compressed_rows(...,
    checksummed=True)``), computed in the worker too (~1 ms per MB of stream).
    """
    data = np.ascontiguousarray(row).tobytes()
    if _isal_zlib is not None:
        stream = _isal_zlib.compress(data, min(level, 3))
    else:
        stream = zlib.compress(data, level)
    return with_fletcher32(stream) if checksum else stream


def append_compressed_rows(dataset: h5py.Dataset, chunks: Sequence[bytes], *,
                           checksummed: bool = False) -> int:
    """Append rows given as :func:`compress_row` chunks; returns the dataset's new length.

    The dataset must hold one row per chunk and use gzip (what :func:`create_rows` makes for
    images). ``checksummed``: the chunks end with their fletcher32 (``compress_row(...,
    checksum=True)``); else a dataset with fletcher32 gets it here.
    """
    if dataset.chunks is None or dataset.chunks[0] != 1 or dataset.compression != "gzip":
        raise ValueError(f"{dataset.name}: expected gzip compression and one row per chunk")
    start = dataset.shape[0]
    dataset.resize(start + len(chunks), axis=0)
    origin = (0,) * (dataset.ndim - 1)
    wanted = dataset.fletcher32  # False in a partial file begun before checksums
    for i, chunk in enumerate(chunks):
        if wanted and not checksummed:
            chunk = with_fletcher32(chunk)
        elif checksummed and not wanted:
            chunk = chunk[:-4]
        dataset.id.write_direct_chunk((start + i, *origin), chunk)
    return start + len(chunks)


def read_compressed_rows(dataset: h5py.Dataset, first: int, last: int, *,
                         checksummed: bool = False) -> list[bytes]:
    """Rows ``first:last`` of a one-row-per-chunk gzip dataset as :func:`compress_row` chunks
    (raw, not decompressed), for :func:`append_compressed_rows`. A chunk's fletcher32, where
    the dataset has it, is checked (DamagedError naming the dataset); ``checksummed``: the
    chunks are returned with it (given one where the dataset has none), else without."""
    origin = (0,) * (dataset.ndim - 1)
    raw = [dataset.id.read_direct_chunk((i, *origin))[1] for i in range(first, last)]
    if dataset.fletcher32:
        bodies = [without_fletcher32(dataset, first + i, c) for i, c in enumerate(raw)]
        return raw if checksummed else bodies
    return [with_fletcher32(c) for c in raw] if checksummed else raw


def truncate_rows(dataset: h5py.Dataset, length: int) -> None:
    """Cut a growable dataset back to ``length`` rows (used when resuming)."""
    if dataset.shape[0] > length:
        dataset.resize(length, axis=0)


def read_rows(dataset: h5py.Dataset, first: int, last: int) -> np.ndarray:
    """Rows ``first:last`` of a row dataset; a chunk that fails its checksum is one
    DamagedError line naming the file and the dataset."""
    with reading(dataset):
        return dataset[first:last]


def iter_rows(
    dataset: h5py.Dataset, block_size: int, start: int = 0, stop: int | None = None
) -> Iterator[tuple[int, np.ndarray]]:
    """Yield ``(first_index, block)`` over rows ``start:stop`` in blocks of ``block_size``."""
    stop = dataset.shape[0] if stop is None else min(stop, dataset.shape[0])
    for first in range(start, stop, block_size):
        yield first, read_rows(dataset, first, min(first + block_size, stop))


def write_json(group: h5py.Group, name: str, value: Any) -> None:
    """Store a JSON-serialisable value as a string attribute of ``group``."""
    group.attrs[name] = json.dumps(value, sort_keys=True)


def read_json(group: h5py.Group, name: str, default: Any = None) -> Any:
    """Read a value stored by :func:`write_json`."""
    if name not in group.attrs:
        return default
    return json.loads(group.attrs[name])
