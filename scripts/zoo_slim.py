"""Make the shipped zoo small (issue #61; run once, idempotent): model_cards/ 46 MB -> ~12 MB.

- Each agent checkpoint held every seed's whole SB3 model (actor, critic, their targets and
  both Adam states: 4-5.6 MB a seed); a zoo user only acts. It becomes inference-only
  (:func:`retinakit.agent.artifact.slim_copy`: the primary seed's actor and normaliser, the
  learning curves, a features agent's vision model; same id, ``training_state`` False). The
  actions are the same bits (the same SB3 actor and ``predict``): the Table V evaluations the
  cards publish, run again on the slim files, give what the full files give.
- Every checkpoint's datasets stored without a filter (split indices, histories, weights) are
  gzip-compressed (:func:`retinakit.artifacts.copy_compressed`), the same values in fewer bytes.

Each rewritten file is compared with the one it replaces (every dataset's values and every
attribute, outside the agents' seed groups) before it takes its place.

    .venv/bin/python scripts/zoo_slim.py
"""

import os
from pathlib import Path

import h5py
import numpy as np

from retinakit.agent.artifact import has_training_state, slim_copy
from retinakit.artifacts import copy_compressed
from retinakit.zoo.registry import list_models, zoo_dir


def unfiltered(path: Path) -> bool:
    """Whether the file has a dataset that copy_compressed would compress."""
    found = []
    with h5py.File(path, "r") as fh:
        fh.visititems(lambda name, node: found.append(name) if isinstance(node, h5py.Dataset)
                      and node.compression is None and node.shape and node.nbytes > 4096
                      else None)
    return bool(found)


def recompress(src: Path, dst: Path) -> None:
    with h5py.File(src, "r") as fin, h5py.File(dst, "w") as fout:
        for key, value in fin.attrs.items():
            fout.attrs[key] = value
        for name in fin:
            copy_compressed(fin[name], fout, name)


def same_contents(old: Path, new: Path) -> list[str]:
    """What differs between the two files, outside agents/ (empty: nothing)."""
    differ = []
    with h5py.File(old, "r") as a, h5py.File(new, "r") as b:
        def visit(name, node):
            if name.startswith("agents"):
                return
            other = b.get(name)
            if other is None:
                differ.append(name)
                return
            if isinstance(node, h5py.Dataset) and not np.array_equal(node[()], other[()]):
                differ.append(name)
            for key, value in node.attrs.items():
                if not np.array_equal(np.asarray(value), np.asarray(other.attrs.get(key))):
                    differ.append(f"{name}@{key}")
        a.visititems(visit)
        differ += [k for k, v in a.attrs.items() if k != "schema_version"
                   and not np.array_equal(np.asarray(v), np.asarray(b.attrs.get(k)))]
    return differ


if __name__ == "__main__":
    for entry in list_models():
        path = zoo_dir() / entry.checkpoint
        new = path.with_name(path.stem + ".slim.h5")
        with h5py.File(path, "r") as fh:
            full_agent = entry.kind == "agent" and has_training_state(fh)
        if full_agent:
            slim_copy(path, new)
        elif unfiltered(path):
            recompress(path, new)
        else:
            print(f"{entry.name}: already small ({os.path.getsize(path) / 1e6:.2f} MB)")
            continue
        differ = same_contents(path, new)
        if differ:
            new.unlink()
            raise SystemExit(f"{entry.name}: the rewritten file differs in {differ[:5]}")
        before = os.path.getsize(path)
        if os.path.getsize(new) >= before:  # HDF5's chunk index can outweigh what gzip saves
            new.unlink()
            print(f"{entry.name}: no smaller compressed ({before / 1e6:.2f} MB)")
            continue
        os.replace(new, path)
        print(f"{entry.name}: {before / 1e6:.2f} MB -> {os.path.getsize(path) / 1e6:.2f} MB")
