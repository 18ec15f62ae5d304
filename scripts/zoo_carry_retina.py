"""Make the zoo's earlier retina models self-contained (run once, round 2).

resnet64_retina and resnet128_retina were trained on cortical images of the retina
``runs/r2/retina.h5`` (id 498e852724a44ab1: the shipped 8k tessellation, seed 0, for 320x200
images, as their cards record), which was not kept. ``retinakit retina build --nodes 8000
--seed 0 --width 320 --height 200`` makes the same retina from the same shipped tessellation;
this script writes it into their zoo checkpoints as ``/retina`` (vision/store.py), so ``zoo get``
gives a file that runs on camera images alone. Check: Table V with the zoo's resnet64_retina as
the dynamics agent's locator gives its card's -0.159 ± 0.057 again (RESULTS.md, any object).

    .venv/bin/python scripts/zoo_carry_retina.py
"""

import tempfile
from pathlib import Path

import h5py

from retinakit.retina.build import RetinaBuildConfig, build_retina
from retinakit.vision.store import write_retina
from retinakit.zoo.registry import list_models, zoo_dir

NAMES = ("resnet64_retina", "resnet128_retina")

if __name__ == "__main__":
    with tempfile.TemporaryDirectory() as tmp:
        retina = Path(tmp) / "retina.h5"
        build_retina(RetinaBuildConfig(out=str(retina), nodes=8000, seed=0, width=320,
                                       height=200), show_progress=False)
        for entry in list_models():
            if entry.name in NAMES:
                path = zoo_dir() / entry.checkpoint
                with h5py.File(path, "a") as fh:
                    write_retina(fh, retina)
                print(f"{path}: carries {retina.name} now")
