"""Checksums of artifact datasets: written with every artifact, verified by every reader.

The rule (CONTRIBUTING.md, "Checksums"):

- Row datasets (:func:`retinakit.artifacts.create_rows`: images, cortical images, labels,
  histories) carry HDF5's ``fletcher32`` filter: each chunk is stored with a checksum that HDF5
  checks on every read of that chunk, so a damaged image fails where it is read and nothing is
  read twice. Rows appended as precompressed chunks (``append_compressed_rows``) get the same
  checksum from :func:`with_fletcher32`.
- Every other dataset (weights, models, blobs, a retina's matrices, an evaluation's arrays,
  scalars) gets a ``sha256`` attribute of its dtype, shape and values when the artifact is
  finished (:func:`seal`, called by ``ArtifactWriter``): datasets rewritten while a run goes on
  (the best weights, the checkpoint slots) are hashed once, as they end. Loaders read such a
  dataset through :func:`read_verified`, which compares it.
- A finished artifact records root attribute ``checksums`` (:data:`CHECKSUMS_VERSION`). Files
  written before have none: they load as before, and ``retinakit verify`` says "no checksums
  recorded".

A failed check is one :class:`~retinakit.errors.DamagedError` line naming the file and the
dataset; an OSError that HDF5 raises while reading a damaged chunk is translated into the same
(:func:`reading`). :func:`require_finite` is the matching rule for results: an evaluation, a
loss or an exported model's outputs that are NaN or infinite are refused, not written.
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from retinakit.errors import ArtifactError, DamagedError, NonFiniteError

#: Dataset attribute: SHA-256 of a dataset without fletcher32 (see :func:`dataset_sha256`).
SHA256_ATTR = "sha256"
#: Root attribute of a finished artifact whose datasets carry checksums: the rule's version.
CHECKSUMS_ATTR = "checksums"
CHECKSUMS_VERSION = 1
#: Datasets without fletcher32 larger than this are not hashed at :func:`seal` (only row
#: datasets of a partial file begun before checksums can be: reading gigabytes of images again
#: to hash them would double a stage's reads); ``verify`` lists them as unchecked.
SEAL_MAX_BYTES = 1 << 30
#: Bytes per read when hashing a dataset (bounded memory whatever its size).
_HASH_BLOCK_BYTES = 64 << 20

_MOD = 65535
_WORDS_PER_BLOCK = 1 << 20
_WORD_INDEX = np.arange(_WORDS_PER_BLOCK, dtype=np.int64)


def fletcher32(data: bytes | memoryview | np.ndarray) -> int:
    """HDF5's Fletcher-32 checksum of ``data`` (``H5_checksum_fletcher32``: big-endian 16-bit
    words, an odd last byte as the high byte of a word), computed with numpy.

    HDF5 reduces its sums modulo 65535 as it goes, by end-around carries that keep a non-zero
    sum in 1..65535; the closed form below gives the same value (tests compare it with chunks
    HDF5 wrote)."""
    buf = np.frombuffer(data, dtype=np.uint8)
    if buf.size % 2:
        buf = np.concatenate([buf, np.zeros(1, np.uint8)])
    words = buf.view(">u2")
    n = words.size
    total = 0  # sum of the words: HDF5's sum1
    weighted = 0  # sum of i * word_i; HDF5's sum2 is n * total - weighted
    for start in range(0, n, _WORDS_PER_BLOCK):
        block = words[start:start + _WORDS_PER_BLOCK].astype(np.int64)
        block_sum = int(block.sum())
        total += block_sum
        weighted += start * block_sum + int(np.dot(_WORD_INDEX[:block.size], block))
    if total == 0:
        return 0
    sum2 = n * total - weighted
    return (((sum2 - 1) % _MOD + 1) << 16) | ((total - 1) % _MOD + 1)


def with_fletcher32(chunk: bytes) -> bytes:
    """A filtered chunk as HDF5 stores it with fletcher32 last in the pipeline (h5py's order):
    the bytes, then their checksum (4 bytes, little-endian)."""
    return bytes(chunk) + fletcher32(chunk).to_bytes(4, "little")


def without_fletcher32(dataset: h5py.Dataset, index: int, chunk: bytes) -> bytes:
    """The bytes of a raw chunk read from a fletcher32 dataset, its checksum checked and
    removed (``read_direct_chunk`` returns them unchecked); DamagedError when it fails."""
    body, stored = chunk[:-4], int.from_bytes(chunk[-4:], "little")
    if len(chunk) < 4 or fletcher32(body) != stored:
        raise DamagedError(f"{dataset.file.filename}: dataset {dataset.name} is damaged (row "
                           f"{index} fails its checksum)")
    return body


def dataset_sha256(ds: h5py.Dataset) -> str:
    """SHA-256 of a dataset's dtype, shape and values, read in blocks of rows."""
    digest = hashlib.sha256(f"{ds.dtype.str}\0{ds.shape}\0".encode())
    if ds.shape == () or ds.size == 0:
        if ds.shape == ():
            digest.update(value_bytes(np.asarray(ds[()])))
        return digest.hexdigest()
    row_bytes = max(1, ds.size // ds.shape[0] * ds.dtype.itemsize)
    step = max(1, _HASH_BLOCK_BYTES // row_bytes)
    for first in range(0, ds.shape[0], step):
        digest.update(value_bytes(np.asarray(ds[first:first + step])))
    return digest.hexdigest()


def value_bytes(values: np.ndarray) -> bytes:
    """The bytes of an array's values; strings (HDF5 variable-length, read as objects) by their
    UTF-8 text, not by the addresses an object array holds."""
    if values.dtype.kind != "O":
        return np.ascontiguousarray(values).tobytes()
    return b"\0".join(v if isinstance(v, bytes) else str(v).encode() for v in values.ravel())


def _datasets(fh: h5py.Group) -> list[h5py.Dataset]:
    found: list[h5py.Dataset] = []
    fh.visititems(lambda _, obj: found.append(obj) if isinstance(obj, h5py.Dataset) else None)
    return found


def _stored_bytes(ds: h5py.Dataset) -> int:
    return int(ds.size) * ds.dtype.itemsize


def seal(fh: h5py.File) -> None:
    """Record the checksums of a finished artifact: a ``sha256`` attribute on every dataset
    without fletcher32 (up to :data:`SEAL_MAX_BYTES`), and the root ``checksums`` attribute.
    ``ArtifactWriter`` calls it as a stage ends, so every writer gets it."""
    for ds in _datasets(fh):
        if ds.fletcher32 or _stored_bytes(ds) > SEAL_MAX_BYTES:
            continue
        ds.attrs[SHA256_ATTR] = dataset_sha256(ds)
    fh.attrs[CHECKSUMS_ATTR] = CHECKSUMS_VERSION


def unseal(fh: h5py.File) -> None:
    """Drop the recorded sha256s of a finished artifact that becomes partial again (a training
    that goes on rewrites its weights); :func:`seal` records them again when it ends."""
    for ds in _datasets(fh):
        if SHA256_ATTR in ds.attrs:
            del ds.attrs[SHA256_ATTR]
    if CHECKSUMS_ATTR in fh.attrs:
        del fh.attrs[CHECKSUMS_ATTR]


def rewritten(ds: h5py.Dataset) -> None:
    """Forget the recorded sha256 of a dataset about to be rewritten in place (a checkpoint
    slot, the best weights): a stale one would read as damage; :func:`seal` records the new
    one when the artifact is finished again."""
    if SHA256_ATTR in ds.attrs:
        del ds.attrs[SHA256_ATTR]


def damaged(ds: h5py.Dataset, how: str) -> DamagedError:
    """The one-line error of a dataset that failed a check."""
    return DamagedError(f"{ds.file.filename}: dataset {ds.name} is damaged ({how}); nothing "
                        "was computed from it (`retinakit verify` checks the whole file)")


#: What HDF5 says when a chunk's filter (fletcher32, or gzip on garbage) fails.
_FILTER_FAILED = ("filter returned failure", "Fletcher32", "data error detected")


def is_damage(exc: BaseException) -> bool:
    """Whether an OSError from h5py says that stored data failed its filter (a checksum or a
    decompression of damaged bytes)."""
    return isinstance(exc, OSError) and any(s in str(exc) for s in _FILTER_FAILED)


@contextmanager
def reading(ds: h5py.Dataset) -> Iterator[None]:
    """Reads of ``ds`` inside the block: a damaged chunk becomes one DamagedError line naming
    the file and the dataset instead of h5py's OSError."""
    try:
        yield
    except OSError as exc:
        if is_damage(exc):
            raise damaged(ds, "a chunk fails its checksum") from None
        raise


def read_verified(ds: h5py.Dataset) -> Any:
    """All of a dataset (``ds[()]``), checked against its recorded ``sha256`` where it has one
    (fletcher32 datasets are checked by HDF5 as they are read)."""
    with reading(ds):
        values = ds[()]
    recorded = ds.attrs.get(SHA256_ATTR)
    if recorded is not None:
        if isinstance(recorded, bytes):
            recorded = recorded.decode()
        digest = hashlib.sha256(f"{ds.dtype.str}\0{ds.shape}\0".encode())
        digest.update(value_bytes(np.asarray(values)))
        if digest.hexdigest() != str(recorded):
            raise damaged(ds, "its sha256 differs from the one recorded when it was written")
    return values


def require_finite(values: Any, what: str) -> None:
    """Refuse a result that is NaN or infinite: NonFiniteError (one line) naming ``what``."""
    arr = np.asarray(values, dtype=np.float64)
    bad = ~np.isfinite(arr)
    if bad.any():
        count = f"{int(bad.sum())} of {arr.size} values" if arr.size > 1 else "it"
        kinds = sorted({"NaN" if np.isnan(v) else "infinite" for v in arr[bad].ravel()[:1000]})
        raise NonFiniteError(f"{what} came out {' / '.join(kinds)} ({count}); refused, "
                             "nothing was written as a result")


# --------------------------------------------------------------------------------------------
# Verifying whole files (``retinakit verify``)
# --------------------------------------------------------------------------------------------


@dataclass
class Verdict:
    """What :func:`verify_file` found in one file."""

    path: Path
    status: str
    """"ok", "damaged", "no checksums recorded" (written before checksums; nothing detectably
    wrong) or "unreadable" (not an artifact, not HDF5)."""
    detail: str = ""
    damaged: list[str] = field(default_factory=list)
    """Names of the datasets that failed."""
    checked: int = 0
    unchecked: list[str] = field(default_factory=list)

    @property
    def failed(self) -> bool:
        """Whether the file is damaged or unreadable."""
        return self.status in ("damaged", "unreadable")

    def line(self) -> str:
        """The file's one line of ``retinakit verify``."""
        text = f"{self.path}: {self.status}"
        return f"{text} ({self.detail})" if self.detail else text


def _check_fletcher(ds: h5py.Dataset) -> bool:
    """Whether every chunk of a fletcher32 dataset passes its checksum, read raw (no
    decompression: HDF5 appends the checksum after the other filters)."""
    if not _fletcher32_last(ds):  # another tool's filter order: let HDF5 check as it reads
        return _reads(ds)
    ok = True

    def visit(info: Any) -> None:
        nonlocal ok
        if not ok:
            return
        mask, raw = ds.id.read_direct_chunk(info.chunk_offset)
        if mask:  # a filter was skipped for this chunk: read it through HDF5
            try:
                ds[tuple(slice(o, o + c) for o, c in zip(info.chunk_offset, ds.chunks,
                                                         strict=True))]
            except OSError:
                ok = False
        elif len(raw) < 4 or fletcher32(raw[:-4]) != int.from_bytes(raw[-4:], "little"):
            ok = False

    try:
        ds.id.chunk_iter(visit)
    except AttributeError:  # pragma: no cover - h5py/HDF5 without chunk_iter
        return _reads(ds)
    return ok


def _fletcher32_last(ds: h5py.Dataset) -> bool:
    """Whether fletcher32 is the last filter of ``ds`` (its checksum the raw chunk's tail)."""
    plist = ds.id.get_create_plist()
    count = plist.get_nfilters()
    return count > 0 and plist.get_filter(count - 1)[0] == h5py.h5z.FILTER_FLETCHER32


def _check_sha256(ds: h5py.Dataset) -> bool:
    recorded = ds.attrs[SHA256_ATTR]
    recorded = recorded.decode() if isinstance(recorded, bytes) else str(recorded)
    try:
        return dataset_sha256(ds) == recorded
    except OSError:
        return False


def verify_file(path: str | os.PathLike) -> Verdict:
    """Check every dataset of an artifact that carries a checksum (fletcher32 chunks raw, sha256
    attributes by hashing); a file without any says so, and still fails where a
    dataset does not read (gzip of damaged bytes)."""
    from retinakit.artifacts import _info_from_file, _open_h5

    path = Path(path)
    try:
        fh = _open_h5(path, "a retinakit artifact")
    except ArtifactError as exc:
        return Verdict(path, "unreadable", str(exc).removeprefix(f"{path}: "))
    with fh:
        try:
            info = _info_from_file(path, fh, None)
        except ArtifactError as exc:
            return Verdict(path, "unreadable", str(exc).removeprefix(f"{path}: "))
        verdict = Verdict(path, "ok")
        recorded = CHECKSUMS_ATTR in fh.attrs
        for ds in _datasets(fh):
            if ds.fletcher32:
                good = _check_fletcher(ds)
            elif SHA256_ATTR in ds.attrs:
                good = _check_sha256(ds)
            else:
                verdict.unchecked.append(ds.name)
                if ds.compression is not None and not _reads(ds):
                    verdict.damaged.append(ds.name)  # compressed garbage shows without a sum
                continue
            verdict.checked += 1
            if not good:
                verdict.damaged.append(ds.name)
    if verdict.damaged:
        verdict.status = "damaged"
        verdict.detail = "dataset " + ", ".join(verdict.damaged[:5]) + (
            f" and {len(verdict.damaged) - 5} more" if len(verdict.damaged) > 5 else "")
    elif not recorded and verdict.checked == 0:
        verdict.status = "no checksums recorded"
        verdict.detail = "written before retinakit checksummed artifacts; nothing to verify"
    elif not info.complete:
        verdict.detail = (f"partial file: {verdict.checked} row datasets checked; the rest are "
                          "checksummed when it is finished")
    else:
        verdict.detail = f"{verdict.checked} datasets checked"
        if verdict.unchecked:
            verdict.detail += f"; {len(verdict.unchecked)} without a checksum"
    return verdict


def _reads(ds: h5py.Dataset) -> bool:
    """Whether a compressed dataset without a checksum decompresses (block by block)."""
    try:
        if ds.shape == () or ds.size == 0:
            ds[()]
            return True
        row_bytes = max(1, ds.size // ds.shape[0] * ds.dtype.itemsize)
        step = max(1, _HASH_BLOCK_BYTES // row_bytes)
        for first in range(0, ds.shape[0], step):
            ds[first:first + step]
    except OSError:
        return False
    return True


def artifact_files(paths: list[str | os.PathLike]) -> list[Path]:
    """The files ``retinakit verify`` checks: each file given, and every ``.h5`` under each
    folder given (a zoo), in name order."""
    found: list[Path] = []
    for item in map(Path, paths):
        if item.is_dir():
            found.extend(sorted(p for p in item.rglob("*.h5") if p.is_file()))
        else:
            found.append(item)
    return found


def verify_paths(paths: list[str | os.PathLike]) -> list[Verdict]:
    """:func:`verify_file` of every file of :func:`artifact_files`; ArtifactError when a folder
    holds none."""
    files = artifact_files(paths)
    for item in map(Path, paths):
        if item.is_dir() and not any(f.is_relative_to(item) for f in files):
            raise ArtifactError(f"{item}: folder holds no .h5 files")
    return [verify_file(f) for f in files]
