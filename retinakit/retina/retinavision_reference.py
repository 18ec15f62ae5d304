"""RetinaVision's receptive-field generation and sampling, one node at a time, for validation.

RetinaVision (Ozimek et al., University of Glasgow; ``github.com/Pozimek/RetinaVision``) makes
a retina from a unit-disk tessellation (its ``rf_generation.rf_ozimek``) and samples images
with it (``retina.Retina.sample``). This module follows its published steps, written anew and
independently of retinakit's vectorised kernels (:mod:`retinakit.retina.receptive_fields`), so
the tests and the agreement figures of ``docs/design.md`` compare ``retina import`` with the
kernels RetinaVision itself would produce:

1. ``dist_5``: each node's mean distance to its 5 nearest neighbours; the tessellation (sorted
   by eccentricity) is scaled so that the smallest ``dist_5`` of its first 20 nodes is
   ``mean_rf`` px.
2. Per node, from the scaled (true) position: angle ``atan2(y, x)``, eccentricity ``|(x, y)|``;
   ``sigma = sigma_base * dist_5 ** sigma_power``; width ``max(min_kernel, ceil(kernel_ratio *
   dist_5))``.
3. The position is rounded to the kernel grid (odd width: the nearest integer; even width: the
   half-integer on the node's side of the nearest integer; Python 2 ``round``, halves away from
   zero). The node table keeps the rounded x, y: ``[x, y, ecc, angle, dist_5, sigma, width]``.
4. The kernel: a width x width Gaussian of ``sigma`` over the pixel offsets ``i - (w - 1) / 2``
   from the patch centre, centred at the sub-pixel offset (true - rounded position),
   normalised to sum 1. (So every Gaussian sits at its node's true position.)
5. Sampling at an integer fixation (row, column): node i's patch is the w x w block whose
   first row/column is ``int(c + fixation - w / 2 + 0.5)`` of the image padded with NaN by
   the lens width; pixels off the image drop out and the kernel is renormalised by the
   weight left (NaN where nothing is left).

Per-node Python loops: slow (seconds for 50k nodes), for tests and measurements only.

:func:`measure_agreement` gives the figures of ``docs/design.md`` (#58): RetinaVision's 50k
retina regenerated from its tessellation, against ``retina import`` of its node table with
each ``--centres``, on a photograph and a noise image::

    python -m retinakit.retina.retinavision_reference --reference "$RETINAKIT_RETINAVISION_DATA" \
        --out results/retinavision/agreement.json
"""

from __future__ import annotations

import argparse
import json
import math
import os
import tempfile
import time
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree


def py2_round(v: float) -> float:
    """Python 2's ``round``: the nearest integer, halves away from zero."""
    return math.copysign(math.floor(abs(v) + 0.5), v)


def grid_centre(v: float, width: int) -> float:
    """Step 3: the kernel-grid centre of coordinate ``v`` for a kernel ``width`` wide."""
    r = py2_round(v)
    if int(width) % 2 != 0:
        return r
    return r + float(np.sign(v - r)) * 0.5


def generate(points: np.ndarray, *, kernel_ratio: float = 2.4, sigma_base: float = 0.5,
             sigma_power: float = 1.0, mean_rf: float = 1.0,
             min_kernel: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """Steps 1-3 for unit-disk ``points`` (N, 2) sorted by eccentricity (defaults: the
    parameters of RetinaVision's shipped 50k and 8k tables). Returns the node table (N, 7)
    and each node's sub-pixel offset (N, 2) from its rounded centre (step 4's input)."""
    points = np.asarray(points, dtype=np.float64)
    d, _ = cKDTree(points).query(points, k=6)
    dist_5 = d[:, 1:].mean(axis=1)
    scale = mean_rf / dist_5[:20].min()
    loc = np.zeros((len(points), 7))
    offsets = np.zeros((len(points), 2))
    for i, (x, y) in enumerate(points * scale):
        d5 = dist_5[i] * scale
        width = max(min_kernel, int(math.ceil(kernel_ratio * d5)))
        cx, cy = grid_centre(x, width), grid_centre(y, width)
        loc[i] = (cx, cy, math.hypot(x, y), math.atan2(y, x), d5,
                  sigma_base * d5 ** sigma_power, width)
        offsets[i] = (x - cx, y - cy)
    return loc, offsets


def offsets_from_table(loc: np.ndarray) -> np.ndarray:
    """The sub-pixel offsets (N, 2) of a shipped node table: the true position its ecc and
    angle columns give (step 2) minus its rounded x, y."""
    true = np.c_[loc[:, 2] * np.cos(loc[:, 3]), loc[:, 2] * np.sin(loc[:, 3])]
    return true - loc[:, :2]


def kernel(width: int, offset: tuple[float, float], sigma: float) -> np.ndarray:
    """Step 4 (its ``gausskernel``, then normalised): rows are image rows (y)."""
    shift = (width - 1) / 2.0
    # The offset's fractional part, as RetinaVision takes it (|offset| <= 0.5: the offset).
    dx = offset[0] - math.trunc(offset[0])
    dy = offset[1] - math.trunc(offset[1])
    k = np.zeros((width, width))
    for col in range(width):
        for row in range(width):
            r2 = (col - shift - dx) ** 2 + (row - shift - dy) ** 2
            k[row, col] = math.exp(-r2 / (2 * sigma**2)) / math.sqrt(2 * math.pi * sigma**2)
    return k / k.sum()


def kernels(loc: np.ndarray, offsets: np.ndarray, nodes=None) -> dict[int, np.ndarray]:
    """Step 4 for ``nodes`` (default all): {node index: normalised kernel}. Zero ``offsets``
    give kernels centred on the rounded positions (what ``retina import --centres rounded``
    computes)."""
    nodes = range(len(loc)) if nodes is None else nodes
    return {int(i): kernel(int(loc[i, 6]), offsets[i], loc[i, 5]) for i in nodes}


def sample(image: np.ndarray, loc: np.ndarray, coeffs: dict[int, np.ndarray],
           fixation: tuple[float, float]) -> np.ndarray:
    """Step 5: samples (N, C) float64 of an (H, W, C) image by the nodes of ``coeffs`` (the
    others, and nodes wholly off the image, give NaN); ``fixation`` is (row, column), cast to
    int as RetinaVision does."""
    image = np.asarray(image, dtype=np.float64)
    if image.ndim == 2:
        image = image[:, :, None]
    fy, fx = int(fixation[0]), int(fixation[1])
    p = 2 * int(np.abs(loc[:, :2]).max() + loc[:, 6].max() / 2.0)  # its lens width
    pic = np.full((image.shape[0] + 2 * p, image.shape[1] + 2 * p, image.shape[2]), np.nan)
    pic[p:-p, p:-p] = image
    out = np.full((len(loc), image.shape[2]), np.nan)
    for i, c in coeffs.items():
        w = loc[i, 6]
        x, y = loc[i, 0] + fx + p, loc[i, 1] + fy + p
        patch = pic[int(y - w / 2 + 0.5):int(y + w / 2 + 0.5),
                    int(x - w / 2 + 0.5):int(x + w / 2 + 0.5)]
        inside = ~np.isnan(patch[:, :, 0])
        left = (c * inside).sum()
        if left > 0:
            out[i] = (np.nan_to_num(patch) * c[:, :, None]).sum(axis=(0, 1)) / left
    return out


# ------------------------------------------------------------------------------------------
# The agreement figures (#58)
# ------------------------------------------------------------------------------------------


def photograph(width: int, height: int) -> np.ndarray:
    """matplotlib's sample photograph ``grace_hopper.jpg`` (512 x 600), RGB uint8, resized
    (bilinear) to (height, width)."""
    import cv2
    import matplotlib

    path = Path(matplotlib.get_data_path()) / "sample_data" / "grace_hopper.jpg"
    bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if bgr is None:
        raise FileNotFoundError(f"{path}: cannot read matplotlib's sample photograph")
    return cv2.resize(bgr, (width, height), interpolation=cv2.INTER_LINEAR)[:, :, ::-1].copy()


def compare(ours: np.ndarray, ref: np.ndarray) -> dict:
    """Pearson r and the largest and mean |difference| (grey levels) over the node values
    (all channels) of the nodes to which RetinaVision gives a value."""
    on = ~np.isnan(ref[:, 0])
    a, b = ours[on].astype(np.float64).ravel(), ref[on].ravel()
    diff = np.abs(a - b)
    r = float(np.corrcoef(a, b)[0, 1])
    return {"r": r, "one_minus_r": 1.0 - r, "max_abs": float(diff.max()),
            "mean_abs": float(diff.mean()), "nodes": int(on.sum())}


def measure_agreement(reference: str | os.PathLike, width: int = 1280, height: int = 800,
                      log=print) -> dict:
    """RetinaVision's retina regenerated from ``reference``'s ``50k_tessellation.mat``
    (checked against its ``ret50k_loc.pkl``) samples a photograph and uniform noise at its
    fixation; ``retina import`` of ``ret50k_loc.pkl`` with each ``--centres`` samples them too
    (both retina paths): :func:`compare` of each. One thread; ~1 min at 1280 x 800."""
    import torch

    from retinakit.retina.build import RetinaImportConfig, import_retina
    from retinakit.retina.interop import CENTRES, import_retinavision

    torch.set_num_threads(1)
    reference = Path(reference)
    table_file = reference / "ret50k_loc.pkl"
    table = import_retinavision(table_file)
    t0 = time.perf_counter()
    loc, offsets = generate(import_retinavision(reference / "50k_tessellation.mat"))
    coeffs = kernels(loc, offsets)
    same_table = {"xy_width_identical": bool(np.array_equal(loc[:, [0, 1, 6]],
                                                            table[:, [0, 1, 6]])),
                  "max_abs_other_columns": float(np.abs(loc - table).max())}
    log(f"regenerated RetinaVision's 50k retina in {time.perf_counter() - t0:.1f} s; against "
        f"ret50k_loc.pkl: {same_table}")
    images = {"photograph": photograph(width, height),
              "noise": np.random.default_rng(0).integers(0, 256, (height, width, 3),
                                                         dtype=np.uint8)}
    fixation = (height / 2, width / 2)  # RetinaVision's (row, column), cast to int there
    refs = {name: sample(image, loc, coeffs, fixation) for name, image in images.items()}
    figures: dict = {}
    with tempfile.TemporaryDirectory() as tmp:
        for centres in CENTRES:
            out = os.path.join(tmp, f"{centres}.h5")
            _, retina = import_retina(RetinaImportConfig(
                file=str(table_file), out=out, width=width, height=height, centres=centres))
            figures[centres] = {}
            for name, image in images.items():
                for path in ("native", "torch"):
                    if path == "native" and retina.path(3) == "torch":
                        continue  # no native path here
                    got = retina.sample(image, backend="auto" if path == "native" else "torch")
                    figures[centres][f"{name}_{path}"] = compare(got, refs[name])
    return {"image_size": [width, height], "table": table_file.name, "nodes": len(table),
            "fixation_xy": [width // 2, height // 2],
            "regenerated_vs_shipped_table": same_table,
            "photograph": "matplotlib sample_data/grace_hopper.jpg, bilinear resize",
            "noise": "uniform uint8 RGB, numpy default_rng(0)", "figures": figures,
            "load_average": list(os.getloadavg()), "cpu_count": os.cpu_count(),
            "date": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(
        prog="python -m retinakit.retina.retinavision_reference",
        description="RetinaVision's own 50k kernels against `retina import` (#58).")
    parser.add_argument("--reference", type=Path, required=True,
                        help="folder with ret50k_loc.pkl and 50k_tessellation.mat")
    parser.add_argument("--width", type=int, default=1280)
    parser.add_argument("--height", type=int, default=800)
    parser.add_argument("--out", type=Path, default=None, help="JSON to write")
    args = parser.parse_args(argv)
    record = measure_agreement(args.reference, args.width, args.height)
    print(f"{'centres':10} {'image_path':18} {'r':>12} {'max |d|':>10} {'mean |d|':>10}")
    for centres, rows in record["figures"].items():
        for key, f in rows.items():
            print(f"{centres:10} {key:18} {f['r']:12.9f} {f['max_abs']:10.2e} "
                  f"{f['mean_abs']:10.2e}")
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(record, indent=1) + "\n")
        print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
