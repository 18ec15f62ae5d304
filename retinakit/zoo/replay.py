"""A zoo card's replay: ``replay.mp4`` (H.264, browser-playable, as rl-zoo3's hub repos carry
one) and ``replay.png`` (the same first episode as a strip, which a card read as Markdown
shows), written by :func:`write_replay` beside the card, which gets a "Replay" section.

An agent replays itself (noiseless episodes seeded from ``DEFAULT_EVAL_SEED``, its training
camera size); a vision model is shown as a locator: the zoo's dynamics agent
(:data:`LOCATOR_AGENT`) driven by the model's (u, v), so the video's cortical image is the one
the network reads. ``retinakit zoo replay NAME`` writes them again.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path

from retinakit.errors import ConfigError

#: The card folder's files.
REPLAY_VIDEO = "replay.mp4"
REPLAY_STRIP = "replay.png"
#: The zoo agent a vision model's replay runs (with ``--locator vision``).
LOCATOR_AGENT = "ddpg_dynamics"
#: Episodes in a card's video (a short one, as the hub repos carry).
REPLAY_EPISODES = 1
#: Width of each step's column in the strip (small: the zoo's files stay small).
STRIP_WIDTH = 128
_SECTION = re.compile(r"\n## Replay\n.*?(?=\n## )", re.S)


@dataclass
class Replay:
    """What :func:`write_replay` wrote."""

    video: Path
    strip: Path
    card: Path
    mean_reward: float


def replay_section(name: str, kind: str) -> str:
    """The card's "Replay" section (Markdown) of a ``kind`` model, pointing at the files beside
    it."""
    how = ("the agent's own noiseless episodes" if kind == "agent" else
           f"the zoo's {LOCATOR_AGENT} agent centres the target where this model locates it")
    return (f"\n## Replay\n\n![{name}: the first episode, step by step]({REPLAY_STRIP})\n\n"
            f"The first episode step by step ({how}): the camera image (the cross is the "
            f"fixation, the red dot the target, the ring where the locator put it), the "
            f"cortical image and the back-projected image. [{REPLAY_VIDEO}]({REPLAY_VIDEO}) "
            f"(H.264) plays it with each step's reward. `retinakit zoo replay "
            f"{name}` writes both again.\n")


def keep_replay_section(card: Path, name: str, kind: str) -> None:
    """After a card is generated again: its "Replay" section, when the replay files are
    beside it."""
    if (card.parent / REPLAY_VIDEO).exists() and (card.parent / REPLAY_STRIP).exists():
        add_replay_section(card, replay_section(name, kind))


def add_replay_section(card: Path, section: str) -> None:
    """Put ``section`` into the card before its "Evaluation" section (replacing an older
    one)."""
    text = card.read_text()
    if _SECTION.search(text):
        text = _SECTION.sub(lambda _: section, text, count=1)
    elif "\n## Evaluation\n" in text:
        text = text.replace("\n## Evaluation\n", section + "\n## Evaluation\n", 1)
    else:
        text = text.rstrip("\n") + "\n" + section
    card.write_text(text)


def write_replay(name: str, root: str | os.PathLike | None = None, *,
                 episodes: int = REPLAY_EPISODES, show_progress: bool = False) -> Replay:
    """Write ``replay.mp4`` and ``replay.png`` into zoo entry ``name``'s folder and the
    "Replay" section into its card (see the module docstring)."""
    from retinakit.agent.evaluate import EvaluateAgentConfig, episode_frames, evaluate_agent
    from retinakit.video import write_strip
    from retinakit.zoo.registry import list_models, zoo_dir

    entries = {e.name: e for e in list_models(root)}
    if name not in entries:
        raise ConfigError(f"{name}: not in the zoo (expected one of {', '.join(entries)})")
    if episodes < 1:
        raise ConfigError(f"--episodes: expected >= 1, found {episodes}")
    folder = zoo_dir(root)
    entry = entries[name]
    checkpoint = folder / entry.checkpoint
    video = checkpoint.parent / REPLAY_VIDEO
    if entry.kind == "agent":
        cfg = EvaluateAgentConfig(agent=str(checkpoint), episodes=episodes, video=str(video),
                                  video_episodes=episodes)
    else:
        if LOCATOR_AGENT not in entries:
            raise ConfigError(f"{name}: a vision model's replay runs the zoo's {LOCATOR_AGENT} "
                              "agent, which this zoo lacks")
        from retinakit.vision import load

        size = load(checkpoint).image_size
        cfg = EvaluateAgentConfig(agent=str(folder / entries[LOCATOR_AGENT].checkpoint),
                                  locator="vision", vision=str(checkpoint), episodes=episodes,
                                  video=str(video), video_episodes=episodes,
                                  width=size[0] or None, height=size[1] or None)
    result = evaluate_agent(cfg, show_progress=show_progress)
    strip = write_strip(episode_frames(result.records[0], cfg.locator == "vision"),
                        checkpoint.parent / REPLAY_STRIP, retina=result.video_retina,
                        display_width=STRIP_WIDTH)
    card = folder / entry.card
    add_replay_section(card, replay_section(name, entry.kind))
    return Replay(video, strip, card, float(result.metrics["mean_reward"]))
