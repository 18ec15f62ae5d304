"""How far batch norm's running averages lag the weights at a given learning rate.

Trains a copy of a trained vision model on its own training split at ``--lr`` (the paper's SGD:
momentum 0.9, weight decay 1e-5, batch 32) and, every ``--every`` batches, measures the MSE on
a fixed sample of its held-out images three ways: with the running averages PyTorch keeps (what
train-vision's validation used before ``--precise-bn``), with the statistics re-estimated from
``--reestimate`` training batches (``--precise-bn``), and with each batch's own statistics.
Writes the series as JSON (the figures quoted in TrainVisionConfig.precise_bn's docstring come
from results/batchnorm_lag/).

    .venv/bin/python scripts/batchnorm_lag.py runs/results/cube/resnet128_retina_fp32.h5 \\
        runs/results/cube/cube_cortical.h5 --out results/batchnorm_lag/resnet128_lr0.01.json
"""

from __future__ import annotations

import argparse
import copy
import json
import sys
import time
from pathlib import Path

import numpy as np
import torch
from torch import nn

from retinakit.artifacts import parent_record, software_versions
from retinakit.vision.data import CorticalData
from retinakit.vision.heldout import load_init_model, load_init_weights
from retinakit.vision.models import build_model, to_input
from retinakit.vision.train import reestimate_batch_norm


def held_out_mse(model: nn.Module, data: CorticalData, rows: np.ndarray,
                 batch_stats: bool) -> float:
    """Mean squared (u, v) error on ``rows``: eval mode, or each batch's own statistics."""
    model.train(batch_stats)
    total = 0.0
    with torch.no_grad():
        for images, targets in data.batches(rows, 32):
            error = model(to_input(images)) - torch.from_numpy(targets)
            total += float((error**2).mean()) * len(images)
    return total / len(rows)


def main(argv: list[str]) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("model", help="a vision_model artifact (its best weights and split)")
    parser.add_argument("data", help="the cortical artifact it was trained on")
    parser.add_argument("--out", required=True, help="the JSON to write")
    parser.add_argument("--lr", type=float, default=0.01)
    parser.add_argument("--batches", type=int, default=600, help="training batches in all")
    parser.add_argument("--every", type=int, default=150, help="measure every this many")
    parser.add_argument("--reestimate", type=int, default=100,
                        help="training batches that re-estimate the statistics")
    parser.add_argument("--held-out", type=int, default=1500, help="held-out images measured")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)
    torch.manual_seed(args.seed)
    init = load_init_model(args.model)
    model = build_model(init.architecture)
    load_init_weights(model, init)
    train_rows, test_rows = init.split.train_index, init.split.test_index
    rng = np.random.default_rng(args.seed)
    held_out = np.sort(rng.choice(test_rows, min(args.held_out, len(test_rows)), replace=False))
    optimizer = torch.optim.SGD(model.parameters(), lr=args.lr, momentum=0.9, weight_decay=1e-5)
    rows = []
    with CorticalData(args.data) as data:

        def measure(batches_done: int, train_loss: float | None) -> None:
            reestimated = copy.deepcopy(model)
            reestimate_batch_norm(
                reestimated, data.batches(train_rows, 32, np.random.default_rng([args.seed, 1])),
                args.reestimate, torch.device("cpu"))
            rows.append({
                "batches": batches_done,
                "train_loss": train_loss,
                "running_averages": held_out_mse(model, data, held_out, batch_stats=False),
                "reestimated": held_out_mse(reestimated, data, held_out, batch_stats=False),
                "batch_statistics": held_out_mse(model, data, held_out, batch_stats=True),
            })
            print(json.dumps(rows[-1]), flush=True)

        measure(0, None)
        batches = data.batches(train_rows, 32, np.random.default_rng([args.seed, 2]), min_batch=2)
        started, loss_sum = time.perf_counter(), 0.0
        for done in range(1, args.batches + 1):
            images, targets = next(batches)
            model.train()
            loss = nn.functional.mse_loss(model(to_input(images)), torch.from_numpy(targets))
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            optimizer.step()
            loss_sum += float(loss.detach())
            if done % args.every == 0:
                measure(done, loss_sum / args.every)
                loss_sum = 0.0
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({
        "model": parent_record(args.model), "data": parent_record(args.data),
        "config": {k: v for k, v in vars(args).items() if k not in ("out", "threads")},
        "threads": args.threads, "seconds": time.perf_counter() - started,
        "software": software_versions(), "rows": rows}, indent=1) + "\n")
    print(f"wrote {out}")


if __name__ == "__main__":
    main(sys.argv[1:])
