"""The docs' pictures, from real outputs of the shipped zoo (run again after the zoo changes):

- ``docs/images/pipeline.png`` (README, docs home): one episode of the zoo's dynamics agent
  steered by the zoo's any-object locator: the camera image, the cortical image the locator's
  retina makes of it, where the ResNet puts the object, and the view after the agent's move.
- ``docs/images/retina_photo_8k.png``, ``retina_photo_50k.png`` (Concepts > The retina): a
  photograph scikit-image bundles (``skimage.data.coffee``, public domain) through the shipped
  8k and 50k retinas (:func:`retinakit.retina.figures.figure_2`, what ``retinakit retina show``
  draws).

    PYTHONPATH=$PWD OMP_NUM_THREADS=1 .venv/bin/python scripts/docs_figures.py

Needs the ``docs`` extra (scikit-image). About half a minute on one core.
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "docs" / "images"
ZOO = ROOT / "model_cards"
AGENT = ZOO / "ddpg_dynamics" / "ddpg_dynamics.h5"
LOCATOR = ZOO / "resnet64_retina_anyobject" / "resnet64_retina_anyobject.h5"
#: The pipeline picture's episode: an object the locator never saw in training, 25 fixations
#: a frame as its card says.
OBJECT = "duck"
SEED = 2000003


def pipeline_figure(out: Path) -> Path:
    """Camera image -> cortical image -> locator -> agent, from one real episode."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from retinakit.agent.evaluate import EvaluateAgentConfig, evaluate_agent
    from retinakit.video import locator_retina, mark_camera
    from retinakit.vision import load

    with tempfile.TemporaryDirectory() as tmp:  # a video is what makes evaluate keep frames
        cfg = EvaluateAgentConfig(agent=str(AGENT), locator="vision", vision=str(LOCATOR),
                                  object=OBJECT, episodes=1, steps=5, seed=SEED, fixations=25,
                                  width=320, height=200,
                                  video=str(Path(tmp) / "episode.png"), video_episodes=1)
        result = evaluate_agent(cfg, show_progress=False)
    episode = result.records[0]
    retina = locator_retina(load(LOCATOR))
    first, after = episode.frames[0], episode.frames[1]
    cortical = np.asarray(retina.cortical(retina.sample(first), dtype=np.uint8))
    centre = np.zeros(2)
    panels = [
        (mark_camera(first, episode.start_uv, None), "camera image (320x200)\n"
         "red: the object (a duck it never saw)"),
        (cortical, f"cortical image ({cortical.shape[1]}x{cortical.shape[0]})\n"
         "the retina: sharp fovea, coarse periphery"),
        (mark_camera(first, None, episode.seen_uv[0]), "locator: ResNet64 on cortical images\n"
         "ring: where it puts the object, (u, v)"),
        (mark_camera(after, episode.uv[0], centre), "agent: DDPG on [u, v, x, y]\n"
         f"one move later: centred (reward {episode.rewards[0]:.3f})"),
    ]
    widths = [p.shape[1] / p.shape[0] for p, _ in panels]
    fig, axes = plt.subplots(1, 4, figsize=(15, 3.3), gridspec_kw={"width_ratios": widths})
    for ax, (image, title) in zip(axes, panels, strict=True):
        ax.imshow(image)
        if ax is axes[2]:  # the locator's (u, v), drawn bolder than the video's thin ring
            h, w = image.shape[:2]
            u, v = episode.seen_uv[0]
            ax.plot([(u + 1) * w / 2], [(v + 1) * h / 2], "o", ms=16, mfc="none", mec="cyan",
                    mew=2)
        ax.set_title(title, fontsize=10)
        ax.set_xticks([])
        ax.set_yticks([])
    fig.subplots_adjust(left=0.01, right=0.99, bottom=0.02, top=0.8, wspace=0.12)
    for left, right in zip(axes[:-1], axes[1:], strict=True):  # arrows between the panels
        y = (left.get_position().y0 + left.get_position().y1) / 2
        fig.patches.append(matplotlib.patches.FancyArrowPatch(
            (left.get_position().x1 + 0.003, y), (right.get_position().x0 - 0.003, y),
            transform=fig.transFigure, arrowstyle="-|>", mutation_scale=16, color="0.25"))
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=80)
    plt.close(fig)
    return out


def photo_figures(out_dir: Path) -> list[Path]:
    """A real photograph through the shipped retinas, each at the camera size retinakit uses
    it at (8k: 320x200, the zoo's; 50k: 1280x800, the paper's): the photo cropped to 16:10."""
    import cv2
    from skimage import data

    from retinakit.retina import Retina, load_tessellation
    from retinakit.retina.figures import figure_2

    photo = data.coffee()[12:387]  # (400, 600, 3) uint8 -> 375 x 600, 16:10
    written = []
    for nodes, size in (("8k", (320, 200)), ("50k", (1280, 800))):
        image = cv2.resize(photo, size, interpolation=cv2.INTER_AREA if size[0] < 600
                           else cv2.INTER_CUBIC)
        retina = Retina.build(load_tessellation(nodes), image_size=size)
        written.append(figure_2(retina, image, out_dir / f"retina_photo_{nodes}.png", dpi=70))
    return written


if __name__ == "__main__":
    from retinakit.threads import set_threads

    set_threads(1)
    for path in [pipeline_figure(OUT / "pipeline.png"), *photo_figures(OUT)]:
        print(path.relative_to(ROOT), file=sys.stderr)
