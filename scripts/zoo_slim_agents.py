"""Rewrite the zoo's agents inference-only (issue #61; run once, idempotent).

Each agent checkpoint in model_cards/ held every seed's whole SB3 model (actor, critic, their
targets and both Adam states: 4-5.6 MB a seed); a zoo user only acts. This keeps the primary
seed's actor and normaliser, the learning curves and a features agent's vision model
(:func:`retinakit.agent.artifact.slim_copy`: same id, ``training_state`` False). The actions are
the same bits (the same SB3 actor and ``predict``): the Table V evaluations the cards publish,
run again on the slim files, give the same per-episode results (notes in the issue).

    .venv/bin/python scripts/zoo_slim_agents.py
"""

import os

import h5py

from retinakit.agent.artifact import has_training_state, slim_copy
from retinakit.zoo.registry import list_models, zoo_dir

if __name__ == "__main__":
    for entry in list_models():
        if entry.kind != "agent":
            continue
        path = zoo_dir() / entry.checkpoint
        with h5py.File(path, "r") as fh:
            full = has_training_state(fh)
        if not full:
            print(f"{entry.name}: already inference-only ({os.path.getsize(path) / 1e6:.2f} MB)")
            continue
        before = os.path.getsize(path)
        slim = path.with_name(path.stem + ".slim.h5")
        slim_copy(path, slim)
        os.replace(slim, path)
        print(f"{entry.name}: {before / 1e6:.2f} MB -> {os.path.getsize(path) / 1e6:.2f} MB")
