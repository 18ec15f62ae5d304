"""How closely `retina import` of RetinaVision's 50k node table samples as RetinaVision (#58).

Regenerates RetinaVision's retina from its 50k tessellation with its own algorithm
(``retinakit.retina.retinavision_reference``: the node table, checked against the shipped
``ret50k_loc.pkl``, and every node's kernel with its sub-pixel offset), samples a photograph
and a noise image with it at RetinaVision's fixation, and compares the node values of the
imports with ``--centres subpixel`` (the default) and ``--centres rounded`` (the import before
#58): Pearson r over all node values (visible nodes, RGB) and the largest and mean absolute
difference in grey levels. Writes the figures as JSON.

    PYTHONPATH=$PWD .venv/bin/python scripts/retinavision_agreement.py \\
        --reference ../shared/reference/retinavision --out results/retinavision/agreement.json

The photograph is matplotlib's sample ``grace_hopper.jpg`` (600 x 512), resized to the image
size (bilinear). Single-threaded; ~1 min for 1280 x 800 on one core.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np
import torch


def photograph(width: int, height: int) -> np.ndarray:
    """matplotlib's sample photograph, RGB uint8, resized to (height, width)."""
    import matplotlib

    path = Path(matplotlib.get_data_path()) / "sample_data" / "grace_hopper.jpg"
    bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if bgr is None:
        raise SystemExit(f"{path}: cannot read the sample photograph")
    return cv2.resize(bgr, (width, height), interpolation=cv2.INTER_LINEAR)[:, :, ::-1].copy()


def compare(ours: np.ndarray, ref: np.ndarray) -> dict:
    """r, largest and mean |difference| over the nodes RetinaVision gives a value."""
    on = ~np.isnan(ref[:, 0])
    a, b = ours[on].astype(np.float64).ravel(), ref[on].ravel()
    diff = np.abs(a - b)
    r = float(np.corrcoef(a, b)[0, 1])
    return {"r": r, "one_minus_r": 1.0 - r, "max_abs": float(diff.max()),
            "mean_abs": float(diff.mean()), "nodes": int(on.sum())}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--reference", type=Path, default=Path("../shared/reference/retinavision"))
    parser.add_argument("--width", type=int, default=1280)
    parser.add_argument("--height", type=int, default=800)
    parser.add_argument("--out", type=Path, default=None, help="JSON to write")
    args = parser.parse_args()
    torch.set_num_threads(1)

    from retinakit.retina import retinavision_reference as rv
    from retinakit.retina.build import RetinaImportConfig, import_retina
    from retinakit.retina.interop import CENTRES, import_retinavision

    w, h = args.width, args.height
    table_file = args.reference / "ret50k_loc.pkl"
    table = import_retinavision(table_file)
    t0 = time.perf_counter()
    loc, offsets = rv.generate(import_retinavision(args.reference / "50k_tessellation.mat"))
    coeffs = rv.kernels(loc, offsets)
    gen_s = time.perf_counter() - t0
    same_table = {"xy_width_identical": bool(np.array_equal(loc[:, [0, 1, 6]],
                                                            table[:, [0, 1, 6]])),
                  "max_abs_other_columns": float(np.abs(loc - table).max())}
    print(f"regenerated RetinaVision's 50k retina in {gen_s:.1f} s; vs ret50k_loc.pkl: "
          f"{same_table}")
    images = {"photograph": photograph(w, h),
              "noise": np.random.default_rng(0).integers(0, 256, (h, w, 3), dtype=np.uint8)}
    fixation = (h / 2, w / 2)  # RetinaVision's (row, column), cast to int there
    refs = {}
    for name, image in images.items():
        t0 = time.perf_counter()
        refs[name] = rv.sample(image, loc, coeffs, fixation)
        print(f"RetinaVision's sampling of the {name}: {time.perf_counter() - t0:.1f} s")
    figures: dict = {}
    with tempfile.TemporaryDirectory() as tmp:
        for centres in CENTRES:
            out = os.path.join(tmp, f"{centres}.h5")
            _, retina = import_retina(RetinaImportConfig(file=str(table_file), out=out, width=w,
                                                         height=h, centres=centres))
            figures[centres] = {}
            for name, image in images.items():
                for path in ("native", "torch"):
                    if path == "native" and retina.path(3) == "torch":
                        continue
                    got = retina.sample(image, backend="torch" if path == "torch" else "auto")
                    figures[centres][f"{name}_{path}"] = compare(got, refs[name])
    print(f"{'centres':10} {'image / path':18} {'r':>12} {'max |d|':>10} {'mean |d|':>10}")
    for centres, rows in figures.items():
        for key, f in rows.items():
            print(f"{centres:10} {key:18} {f['r']:12.9f} {f['max_abs']:10.2e} "
                  f"{f['mean_abs']:10.2e}")
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        record = {"image_size": [w, h], "table": table_file.name, "nodes": len(table),
                  "fixation_xy": [w // 2, h // 2], "regenerated_vs_shipped_table": same_table,
                  "photograph": "matplotlib sample_data/grace_hopper.jpg, bilinear resize",
                  "noise": "uniform uint8 RGB, numpy default_rng(0)",
                  "figures": figures, "load_average": list(os.getloadavg()),
                  "cpu_count": os.cpu_count(),
                  "date": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}
        args.out.write_text(json.dumps(record, indent=1) + "\n")
        print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
