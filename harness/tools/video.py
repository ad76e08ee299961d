"""Write ``rgb_array`` frames to an MP4 (imageio-ffmpeg, streamed) or a GIF (Pillow)."""

from __future__ import annotations

import importlib.util
from pathlib import Path
from typing import Any

import numpy as np

#: File suffixes a video can be written as.
VIDEO_SUFFIXES = (".mp4", ".gif")


class VideoError(ValueError):
    """A video that cannot be written as asked; the message says what was expected."""


def check_video_path(path: Path) -> Path:
    """``path`` if it names an .mp4 or .gif in an existing folder, else a one-line VideoError."""
    path = Path(path)
    if path.suffix.lower() not in VIDEO_SUFFIXES:
        raise VideoError(f"--video expects a file ending in {' or '.join(VIDEO_SUFFIXES)}, got {str(path)!r}")
    if not path.parent.is_dir():
        raise VideoError(f"--video {path}: folder {path.parent} does not exist")
    if path.suffix.lower() == ".mp4" and importlib.util.find_spec("imageio_ffmpeg") is None:
        raise VideoError(f"--video {path}: MP4 needs imageio-ffmpeg (pip install 'ppmp-harness[video]'); "
                         "or write a .gif")
    return path


class VideoWriter:
    """Frames in, a video file out; use as a context manager.

    MP4 frames go to ffmpeg as they come (an episode of LunarLander is 1000
    frames of 600 x 400). A GIF is written at the end, so its frames are kept,
    each reduced to a 256-colour palette image (a third of the RGB bytes).
    """

    def __init__(self, path: Path, fps: float) -> None:
        self.path = check_video_path(path)
        self.fps = float(fps)
        self.frames = 0
        self._gif: list = []
        self._mp4: Any = None  # imageio's writer, for an MP4

    def __enter__(self) -> VideoWriter:
        if self.path.suffix.lower() == ".mp4":
            import imageio.v2 as imageio  # only for an MP4 (its ffmpeg: the video extra, check_video_path)

            # macro_block_size=2: keep the env's own size (yuv420p only needs even sides) instead of
            # scaling every frame up to a multiple of 16.
            self._mp4 = imageio.get_writer(self.path, format="FFMPEG", mode="I", fps=self.fps,
                                           codec="libx264", pixelformat="yuv420p", macro_block_size=2,
                                           ffmpeg_log_level="error")
        return self

    def append(self, frame: np.ndarray) -> None:
        frame = np.asarray(frame, dtype=np.uint8)
        if frame.ndim != 3 or frame.shape[2] != 3:
            raise VideoError(f"expected an RGB frame of shape (height, width, 3), got {frame.shape}")
        if self._mp4 is not None:
            if frame.shape[0] % 2 or frame.shape[1] % 2:  # yuv420p: pad odd sides by one pixel
                frame = np.pad(frame, ((0, frame.shape[0] % 2), (0, frame.shape[1] % 2), (0, 0)), mode="edge")
            self._mp4.append_data(frame)
        else:
            from PIL import Image  # only for a GIF

            self._gif.append(Image.fromarray(frame).quantize(colors=256, method=Image.Quantize.MEDIANCUT))
        self.frames += 1

    def __exit__(self, *exc) -> None:
        if self._mp4 is not None:
            self._mp4.close()
            self._mp4 = None
        elif self._gif and exc[0] is None:
            # GIF delays are in hundredths of a second: 30 fps plays as 33 ms (30.3 fps).
            duration = max(int(round(1000.0 / self.fps)), 20)
            self._gif[0].save(self.path, save_all=True, append_images=self._gif[1:], duration=duration,
                              loop=0, optimize=False)
        self._gif = []
