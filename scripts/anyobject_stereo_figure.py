"""The stereo locator at work on unseen tables: for the first benchmark episode on each of the
hardest test textures (random-test objects, the episode seeds of `evaluate`), the first frame,
the residual of the second view once the table is aligned, and the frame the network is shown;
the red dot is the object's true centre, the green ring the one-camera locator's answer, the
yellow ring the stereo locator's (the zoo's any-object ResNet64, 25 fixations).

    python scripts/anyobject_stereo_figure.py --out docs/results/anyobject/stereo_views.png
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from retinakit.agent.evaluate import DEFAULT_EVAL_SEED  # noqa: E402
from retinakit.sim import make_env  # noqa: E402
from retinakit.vision import VisionLocator, load  # noqa: E402
from retinakit.vision.stereo import DEFAULT_STEREO, second_view, stereo_frame  # noqa: E402

MODEL = "model_cards/resnet64_retina_anyobject/resnet64_retina_anyobject.h5"
TEXTURES = ("terrazzo-1", "terrazzo-2", "stripes-3", "marble-3")
WIDTH, HEIGHT = 320, 200


def mark(image: np.ndarray, uv: np.ndarray, colour: tuple[int, int, int], radius: int) -> None:
    centre = tuple(int(round(x)) for x in (np.clip(uv, -1, 1) + 1) * [WIDTH / 2, HEIGHT / 2])
    cv2.circle(image, centre, radius, colour, -1 if radius <= 3 else 2, cv2.LINE_AA)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--max-episodes", type=int, default=100)
    args = parser.parse_args()
    model = load(ROOT / MODEL)
    plain = VisionLocator(model, fixations=25)
    stereo = VisionLocator(model, fixations=25, stereo=DEFAULT_STEREO)
    env = make_env(object="random-test", table="test", width=WIDTH, height=HEIGHT,
                   observation="image")
    rows: dict[str, np.ndarray] = {}
    try:
        for i in range(args.max_episodes):
            obs, info = env.unwrapped.reset(seed=DEFAULT_EVAL_SEED + i)
            if info["table"] not in TEXTURES or info["table"] in rows:
                continue
            base, image = env.unwrapped, obs["image"]
            standing = second_view(image, base, DEFAULT_STEREO)
            seen = stereo_frame(image, standing) if standing.found else image.copy()
            one, two = plain.locate(image, base), stereo.locate(image, base)
            residual = cv2.cvtColor(np.clip(standing.residual * 3, 0, 255).astype(np.uint8),
                                    cv2.COLOR_GRAY2RGB)
            shown = image.copy()
            for picture in (shown, seen):
                mark(picture, info["oracle_uv"], (255, 0, 0), 3)
                mark(picture, one, (0, 255, 0), 7)
                mark(picture, two, (255, 255, 0), 9)
            label = np.full((HEIGHT, 90, 3), 255, np.uint8)
            cv2.putText(label, info["table"], (4, HEIGHT // 2), cv2.FONT_HERSHEY_SIMPLEX, 0.45,
                        (0, 0, 0), 1, cv2.LINE_AA)
            rows[info["table"]] = np.concatenate([label, shown, residual, seen], axis=1)
            if len(rows) == len(TEXTURES):
                break
    finally:
        env.close()
    header = np.full((24, 90 + 3 * WIDTH, 3), 255, np.uint8)
    for k, title in enumerate(("camera (green: one camera, yellow: stereo)",
                               "residual, table aligned", "what the network sees")):
        cv2.putText(header, title, (96 + k * WIDTH, 17), cv2.FONT_HERSHEY_SIMPLEX, 0.42,
                    (0, 0, 0), 1, cv2.LINE_AA)
    figure = np.concatenate([header, *[rows[t] for t in TEXTURES if t in rows]], axis=0)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(args.out), cv2.cvtColor(figure, cv2.COLOR_RGB2BGR))
    print(f"wrote {args.out} ({len(rows)} textures)")


if __name__ == "__main__":
    main()
