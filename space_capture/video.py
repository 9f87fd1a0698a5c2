"""Offscreen MP4s of episodes (imageio + imageio-ffmpeg)."""

from __future__ import annotations

from pathlib import Path

import imageio.v2 as imageio
import numpy as np


def write_mp4(frames: list[np.ndarray], path: str | Path, fps: float) -> Path:
    """Write RGB frames (H, W, 3) uint8 to an H.264 MP4; returns the path."""
    from space_capture.fileio import atomic_path

    path = Path(path)
    # ffmpeg writes beside it, quietly (a failure is one OutputError); renamed when complete
    with atomic_path(path, "video") as tmp:
        writer = imageio.get_writer(
            tmp, fps=fps, codec="libx264", quality=7, macro_block_size=16, ffmpeg_log_level="quiet"
        )
        with writer:  # (its __enter__ is typed as the base class, without append_data)
            for frame in frames:
                writer.append_data(np.asarray(frame, dtype=np.uint8))
    return path


def read_mp4(path: str | Path) -> np.ndarray:
    """Decode every frame of an MP4 into an array (n, H, W, 3)."""
    return np.stack(list(imageio.mimread(path, memtest=False)))
