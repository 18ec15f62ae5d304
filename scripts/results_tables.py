"""Print RESULTS.md's tables from the evaluation artifacts in runs/results (no hand-typed numbers).

Usage: .venv/bin/python scripts/results_tables.py [runs/results]
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import h5py

from retinakit.artifacts import read_info


def metrics(path: Path) -> dict:
    with h5py.File(path, "r") as fh:
        return json.loads(fh.attrs["metrics"])


def agent_row(label: str, path: Path) -> str:
    if not path.exists():
        return f"| {label} | (not run) | | | |"
    m = metrics(path)
    return (
        f"| {label} | {m['mean_reward']:.3f} ± {m['std_reward']:.3f} | {m['success_rate']:.0%} | "
        f"{m['mean_moves_needed']:.2f} | {m['final_error_px_mean']:.1f} px "
        f"({m['image_width']}x{m['image_height']}) |"
    )


def vision_row(label: str, path: Path) -> str:
    if not path.exists():
        return f"| {label} | (not run) | | | |"
    m = metrics(path)
    info = read_info(path)
    n = m.get("n", m.get("count", ""))
    return (
        f"| {label} | {m['mse']:.4f} | {m['mae']:.3f} | {m['mean_error_px']:.1f} | {n} "
        f"(`{info.id}`) |"
    )


def main(root: Path) -> None:
    agent_head = (
        "| {} | episode reward | success | moves | final error |\n| --- | --- | --- | --- | --- |"
    )
    print(agent_head.format("state vector (100 episodes x 5 steps)"))
    print("| paper: dynamics | -0.163 ± 0.062 | | | |")
    print("| paper: ResNet64 with retina | -0.200 ± 0.074 | | | |")
    for label, name in [
        ("dynamics (oracle)", "tablev_oracle.h5"),
        ("dynamics (colour threshold, as the paper)", "tablev_threshold.h5"),
        ("ResNet64 with retina (vision locator), 10 epochs", "tablev_resnet64_retina.h5"),
        ("ResNet64 with retina (vision locator), 30 epochs", "tablev_resnet64_retina_e30.h5"),
        ("ResNet64 on downscaled images", "tablev_resnet64_downscale.h5"),
        ("ResNet64 features (agent trained on features)", "agent_features_eval.h5"),
        ("12.5k images: ResNet64 with retina, cortex x 0.35 (vision locator)",
         "large/tablev_resnet64_retina.h5"),
        ("12.5k images: ResNet64 with retina, cortex x 0.7 (vision locator)",
         "large/tablev_resnet64_retina_s07.h5"),
        ("12.5k images: ResNet64 on downscaled images (vision locator)",
         "large/tablev_resnet64_downscale.h5"),
        ("12.5k random + 5k guided images: ResNet64 with retina (vision locator)",
         "large/tablev_resnet64_mixed.h5"),
        ("... fine-tuned with 10k more guided images (vision locator)",
         "large/tablev_resnet64_mixed2.h5"),
    ]:
        print(agent_row(label, root / name))
    print()
    print("| vision model (held-out test split) | test MSE | mean abs (u, v) error "
          "| mean error (px) | evaluation |")
    print("| --- | --- | --- | --- | --- |")
    for label, name in [
        ("ResNet64, retina, 10 epochs", "resnet64_retina_eval.h5"),
        ("ResNet64, retina, 30 epochs", "resnet64_retina_e30_eval.h5"),
        ("ResNet128, retina, 10 epochs", "resnet128_retina_eval.h5"),
        ("ResNet64, downscaled baseline, 10 epochs", "resnet64_downscale_eval.h5"),
        ("12.5k images: ResNet64, retina, cortex x 0.35 (42x76), 30 epochs bf16",
         "large/resnet64_retina_eval.h5"),
        ("12.5k images: ResNet64, retina, cortex x 0.7 (82x146), 10 epochs bf16",
         "large/resnet64_retina_s07_eval.h5"),
        ("12.5k images: ResNet64, downscaled baseline (42x76), 30 epochs bf16",
         "large/resnet64_downscale_eval.h5"),
        ("12.5k random + 5k guided images: ResNet64, retina, x 0.35, 55 epochs bf16 (all)",
         "large/resnet64_mixed_eval.h5"),
        ("... fine-tuned on it + 10k more guided images, 24 epochs from lr 0.001 (all)",
         "large/resnet64_mixed2_eval.h5"),
    ]:
        print(vision_row(label, root / name))
        path = root / name
        if path.exists():  # merged data: each input's held-out part
            for row in metrics(path).get("by_source", []):
                print(f"| ... held-out episodes of {Path(row['input']).name} | {row['mse']:.4f} "
                      f"| {row['mae']:.3f} | {row['mean_error_px']:.1f} | {row['n']} |")
    # the generalisation runs, with the first locator and with the fine-tuned one
    for title, cube, suffix in [
        ("ResNet64 retina locator, 10 epochs", "tablev_resnet64_retina.h5", ""),
        ("fine-tuned ResNet64 retina locator", "large/tablev_resnet64_mixed2.h5", "_mixed2"),
    ]:
        folder = "large/" if suffix else ""
        print()
        print(agent_head.format(f"generalisation ({title})"))
        for label, name in [
            ("blue cube (trained on)", cube),
            ("duck (unseen)", f"{folder}gen_duck{suffix}.h5"),
            ("teddy (unseen)", f"{folder}gen_teddy{suffix}.h5"),
            ("two cubes", f"{folder}gen_two_cubes{suffix}.h5"),
        ]:
            print(agent_row(label, root / name))

if __name__ == "__main__":
    main(Path(sys.argv[1] if len(sys.argv) > 1 else "runs/results"))
