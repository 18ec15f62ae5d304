"""Tests of retinakit.video: the H.264 writer shared by evaluate and track, decoded back."""

from __future__ import annotations

import numpy as np
import pytest

from retinakit.errors import ConfigError
from retinakit.retina.retina import Retina
from retinakit.video import (
    FrameComposer,
    VideoFrame,
    VideoWriter,
    check_video_path,
    display_retina,
    read_video,
    write_strip,
    write_video,
)


def moving_square(n: int = 5, size: tuple[int, int] = (101, 63)) -> list[VideoFrame]:
    """Odd-sized camera frames of a blue square crossing a grey table."""
    w, h = size
    frames = []
    for i in range(n):
        img = np.full((h, w, 3), 170, np.uint8)
        x = 10 + i * 15
        img[25:37, x : x + 12] = (20, 30, 220)
        u = (x + 6) / (w / 2) - 1
        frames.append(VideoFrame(img, np.array([u, -0.02]), np.array([u + 0.05, 0.0]),
                                 episode=0, step=i, steps=n - 1,
                                 reward=None if i == 0 else -abs(u), total=None))
    return frames


def test_video_decodes_back_as_h264_with_every_frame(tmp_path):
    frames = moving_square()
    path = write_video(frames, tmp_path / "out" / "v.mp4", fps=4)
    decoded, meta = read_video(path)
    assert meta["codec"] == "h264" and meta["pix_fmt"].startswith("yuv420p")
    assert meta["fps"] == 4
    assert len(decoded) == 5
    h, w = decoded[0].shape[:2]
    assert h % 2 == 0 and w % 2 == 0  # yuv420p needs even sizes; the camera's was odd
    composed = FrameComposer().compose(frames[0])
    assert (w, h) == (composed.shape[1], composed.shape[0])
    # the square moves: consecutive frames differ, in the camera panel most of all
    for a, b in zip(decoded, decoded[1:], strict=False):
        assert np.abs(a.astype(int) - b.astype(int)).mean() > 0.5
    # lossy but faithful: the decoded frame is close to the one composed
    assert np.abs(decoded[0].astype(int) - composed.astype(int)).mean() < 6


def test_panels_show_the_retinas_view(tmp_path):
    frame = moving_square(1)[0]
    retina = display_retina(101, 63)
    panels, labels = FrameComposer(retina).panels(frame)
    assert len(panels) == 3 and len({p.shape[0] for p in panels}) == 1
    camera, cortical, back = panels
    assert camera.shape[:2] == (63, 101)
    # the cortical image is the retina's, at the panel height
    hc, wc = retina.cortical_shape
    assert abs(cortical.shape[1] - round(wc * 63 / hc)) <= 1
    assert "retina" in labels[1]
    # the back-projection keeps the blue square where it was
    assert back[31, 22, 2] > back[31, 22, 0] + 60
    # a camera frame of another size goes through the retina resized to its size
    big = VideoFrame(np.repeat(np.repeat(frame.image, 2, axis=0), 2, axis=1))
    big_camera, big_cortical, _ = FrameComposer(retina).panels(big)[0]
    assert big_camera.shape[:2] == (126, 202) and big_cortical.shape[0] == 126


def test_an_extra_panel_and_a_given_retina(tmp_path):
    from retinakit.retina import SSNNConfig, generate_ssnn

    retina = Retina.build(generate_ssnn(SSNNConfig(nodes=200, iterations=100, seed=0)),
                          image_size=(101, 63))
    frames = moving_square(3)
    for f in frames:
        f.extra = np.zeros((30, 40, 3), np.uint8)
    decoded, _ = read_video(write_video(frames, tmp_path / "e.mp4", retina=retina,
                                        retina_label="tiny"))
    plain = FrameComposer(retina).compose(moving_square(1)[0])
    assert decoded[0].shape[1] > plain.shape[1] + 63  # the extra panel at the panel height


def test_strip_has_a_column_per_frame(tmp_path):
    import cv2

    path = write_strip(moving_square(4), tmp_path / "s.png")
    image = cv2.imread(str(path))
    assert image.shape[1] == 4 * 101 + 3 * 4
    assert image.shape[0] > 3 * 63  # camera, cortical and back-projected images


def test_bad_paths_and_sizes_are_one_line_errors(tmp_path):
    with pytest.raises(ConfigError, match=r"\.mp4 or \.png"):
        check_video_path("x.gif")
    with pytest.raises(ConfigError, match=r"expected a \.mp4 path"):
        check_video_path("x.png", strip=False)
    check_video_path(None)
    with VideoWriter(tmp_path / "w.mp4", 2) as writer:
        writer.add(np.zeros((20, 30, 3), np.uint8))
        with pytest.raises(ValueError, match="must all be"):
            writer.add(np.zeros((22, 30, 3), np.uint8))
