"""The report of ``experiments/tracking.yaml``: the zoo's agent following a moving object.

Every number comes from an evaluation artifact in results/tracking/ or its bench_loop.json
(``retinakit bench loop --json``); none is typed in.
"""

from __future__ import annotations

import json

import h5py

from retinakit.report.blocks import ROOT, Block, made_by, source

EXPERIMENT = "tracking.yaml"
RESULTS = ROOT / "results" / "tracking"
SPEEDS_CM = (1, 2, 5, 10)
LOCATORS = (("oracle", "oracle (exact)"),
            ("cube_only", "cube-only ResNet64 (zoo `resnet64_retina`)"))
#: The issue's targets.
TARGET_PX, TARGET_FOVEA = 8.0, 0.8


def read(name: str) -> tuple[dict, dict] | None:
    path = RESULTS / name
    path = source(path)
    if not path.exists():
        return None
    with h5py.File(path, "r") as fh:
        return json.loads(fh.attrs["metrics"]), json.loads(fh.attrs["config"])


def speed_table() -> list[str]:
    lines = [
        "| speed | locator | loop rate | error, mean / p95 | error, mean / p95 | in the fovea "
        "| at the paper's 1 Hz: error, mean / p95 | in the fovea |",
        "| --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for cm in (0, *SPEEDS_CM):
        for key, label in LOCATORS:
            name = f"{key}_{cm}cm" if cm else f"{key}_static"
            fast, slow = read(f"{name}.h5"), read(f"{name}_1hz.h5")
            if fast is None:
                continue
            m = fast[0]
            speed = f"{m['speed_m_s'] * 100:g} cm/s" if cm else "static"
            row = [speed, label, f"{m['loop_rate_hz']:.1f} Hz",
                   f"{m['error_px_mean']:.1f} / {m['error_px_p95']:.1f} px",
                   f"{m['error_cm_mean']:.2f} / {m['error_cm_p95']:.2f} cm",
                   f"{m['in_fovea']:.0%}"]
            if slow is not None:
                s = slow[0]
                row += [f"{s['error_px_mean']:.1f} / {s['error_px_p95']:.1f} px "
                        f"({s['error_cm_mean']:.1f} cm)", f"{s['in_fovea']:.0%}"]
            else:
                row += ["", ""] if cm else ["(the same: nothing moves)", ""]
            lines.append("| " + " | ".join(row) + " |")
    first = read("oracle_1cm.h5")
    if first is not None:
        m, cfg = first
        lines += ["", f"{m['episodes']} episodes x {m['steps']} steps per row (the same seeds "
                  f"in every row), {m['image_width']}x{m['image_height']} camera, circle of "
                  f"radius {cfg['radius'] * 100:g} cm; the first {m['acquire_steps']} steps of "
                  f"each episode (the first centring from the random start) are left out. "
                  f"Loop held at {m['rate_hz']:g} Hz ({m['dt_s'] * 1000:g} ms of world time per "
                  "step); the 1 Hz columns give the world 1 s per step (the paper's loop), the "
                  "loop itself running as fast as it can."]
    return lines


def target_table() -> list[str]:
    lines = ["| run | loop rate | error, mean / p95 | in the fovea | locator error | "
             "target: mean <= 8 px, fovea >= 80% |", "| --- | --- | --- | --- | --- | --- |"]
    for name, label in (("cube_only_5cm.h5", "held at 25 Hz"),
                        ("cube_only_5cm_fast.h5", "as fast as it can (40 ms world time)")):
        got = read(name)
        if got is None:
            continue
        m = got[0]
        met = m["error_px_mean"] <= TARGET_PX and m["in_fovea"] >= TARGET_FOVEA
        lines.append(f"| blue cube, circle {m['speed_m_s'] * 100:g} cm/s, cube-only ResNet64, "
                     f"{label} | {m['loop_rate_hz']:.1f} Hz | {m['error_px_mean']:.1f} / "
                     f"{m['error_px_p95']:.1f} px | {m['in_fovea']:.0%} | "
                     f"{m['locator_error_px_mean']:.1f} px | {'met' if met else 'not met'} |")
    return lines


def anyobject_table() -> list[str]:
    rows = [("oracle_random_test_5cm.h5", "oracle (exact)"),
            ("cube_only_random_test_5cm.h5", "cube-only ResNet64"),
            ("anyobject_random_test_5cm.h5",
             "any-object ResNet64-coord (zoo `resnet64_retina_anyobject`)"),
            ("anyobject_stereo_random_test_5cm.h5",
             "the same with a second camera (`--stereo 0.075`; run on another machine, an AMD "
             "EPYC: its loop rate is that machine's, with two renders and their comparison "
             "per step)")]
    found = [(read(name), label) for name, label in rows]
    if all(got is None for got, _ in found):
        return ["(The any-object locator did not exist yet when these runs were made: no "
                "unseen-object rows.)"]
    lines = ["| locator | loop rate | error, mean / p95 | in the fovea | locator error |",
             "| --- | --- | --- | --- | --- |"]
    for got, label in found:
        if got is None:
            continue
        m = got[0]
        lines.append(f"| {label} | {m['loop_rate_hz']:.1f} Hz | {m['error_px_mean']:.1f} / "
                     f"{m['error_px_p95']:.1f} px | "
                     f"{m['in_fovea']:.0%} | {m['locator_error_px_mean']:.1f} px |")
    return lines


def loop_table() -> list[str]:
    path = RESULTS / "bench_loop.json"
    path = source(path)
    if not path.exists():
        return []
    bench = json.loads(path.read_text())
    lines = ["| setting | render | retina | network | policy | IK | total (ms, mean / p95) | "
             "loop rate | target | x the paper's ~1 Hz |",
             "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for r in bench["rows"]:
        lat = r["latency_ms"]
        cells = [f"{lat[s]['mean']:.1f}" for s in ("render", "retina", "network", "policy", "ik")]
        target = f">= {r['target_hz']:g} Hz" if r["target_hz"] else ""
        lines.append(f"| {r['name']} | " + " | ".join(cells) + f" | {lat['total']['mean']:.1f} / "
                     f"{lat['total']['p95']:.1f} | {r['loop_rate_hz']:.1f} Hz | {target} | "
                     f"{r['loop_rate_hz']:.0f}x |")
    lines += ["", f"`retinakit bench loop --steps {bench['steps']}` (stage means in ms; one torch "
              "thread unless named; the zoo agent following a cube on a 5 cm/s circle; the "
              "target's 40 ms budget is the total)."]
    return lines


def markdown() -> str:
    return "\n".join([made_by(EXPERIMENT, "the loop's timing: `retinakit bench loop --json`"),
                      "", "Tracking error against the object's speed:", "",
                      *speed_table(), "", "The issue's tracking target:", "", *target_table(),
                      "", "Unseen objects (random-test) at 5 cm/s, held at 25 Hz:", "",
                      *anyobject_table(), "", "Loop latency and rate:", "", *loop_table()])


BLOCKS = (Block("tracking tables", markdown),)
