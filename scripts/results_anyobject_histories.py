"""Ship the training histories of the any-object runs (also the stopped ones) for RESULTS.md.

Copies each run's root attributes (config, parents, software) and ``/history`` from its
vision_model artifact in runs/results/anyobject (finished, or ``.partial`` when stopped) into
results/anyobject/histories/NAME.h5, without weights: the curves the choice of architecture and
start rests on, regenerable by anyone from the repository.

    .venv/bin/python scripts/results_anyobject_histories.py
"""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
RUNS = ROOT / "runs" / "results" / "anyobject"
OUT = ROOT / "results" / "anyobject" / "histories"
#: name -> (artifact stem in RUNS, the cortical data it was trained on): what each run was.
RUN_FILES = {
    "resnet64_scratch": ("resnet64_anyobject_scratch", "anyobject_cortical"),
    "resnet64_from_cube_lr0.001": ("resnet64_anyobject_ft", "anyobject_cortical"),
    "resnet64_coord_scratch": ("resnet64c_anyobject", "anyobject_cortical"),
    "resnet64_coord_finetuned": ("resnet64c_anyobject2", "anyobject2_cortical"),
    "resnet64_coord_procedural": ("resnet64c_anyobject3", "anyobject3_cortical"),
    "resnet64_coord_procedural_ft": ("resnet64c_anyobject4", "anyobject3_cortical"),
    "resnet64_coord_spatial": ("resnet64cs_anyobject", "anyobject3_cortical"),
    "resnet64_coord_spatial_ft": ("resnet64cs_anyobject2", "anyobject3_cortical"),
    "resnet64_coord_spatial_offset": ("resnet64cso_anyobject", "anyobject3_cortical"),
    "resnet64_coord_spatial_offset_centre": ("resnet64cso_anyobject2", "anyobject4_cortical"),
    "resnet64_coord_spatial_offset_textured": ("resnet64cso_anyobject_textured",
                                               "anyobject5_cortical"),
    "resnet64_coord_spatial_offset_cluttered": ("resnet64cso_anyobject_cluttered",
                                                "anyobject6_cortical"),
    "resnet64_coord_spatial_offset_context": ("resnet64csoc_anyobject", "anyobject6_cortical"),
}


def main() -> None:
    OUT.mkdir(parents=True, exist_ok=True)
    for name, (stem, data_stem) in RUN_FILES.items():
        found = [p for p in (RUNS / f"{stem}.h5", RUNS / f"{stem}.h5.partial") if p.exists()]
        if not found:
            print(f"{name}: no artifact ({stem}.h5[.partial]) in {RUNS}, skipped")
            continue
        with (h5py.File(found[0], "r", locking=False) as src,
              h5py.File(OUT / f"{name}.h5", "w") as dst):
            for key, value in src.attrs.items():
                dst.attrs[key] = value
            dst.attrs["stopped"] = found[0].suffix == ".partial"
            src.copy(src["history"], dst, name="history")
            # what predicting the mean (u, v) would score on the validation rows: the scale of
            # the validation MSE
            test = np.sort(src["split/test_index"][:])
            with h5py.File(RUNS / f"{data_stem}.h5", "r", locking=False) as data:
                targets = data["labels/target_uv"][:][test]
            dst.attrs["mean_predictor_mse"] = float(np.mean((targets - targets.mean(0)) ** 2))
        print(f"wrote {OUT / name}.h5 from {found[0].name}")


if __name__ == "__main__":
    main()
