"""Offscreen MP4s of episodes (imageio + imageio-ffmpeg)."""

from __future__ import annotations

from pathlib import Path

import imageio.v2 as imageio
import numpy as np

#: H.264's macroblock [pixels]: a frame's sides are padded up to multiples of it
BLOCK = 16


def encoded_size(width: int, height: int) -> tuple[int, int]:
    """The size [pixels] of the MP4 that :func:`write_mp4` writes from frames of ``width`` x ``height``."""
    return -(-width // BLOCK) * BLOCK, -(-height // BLOCK) * BLOCK


def write_mp4(frames: list[np.ndarray], path: str | Path, fps: float) -> Path:
    """Write RGB frames (H, W, 3) uint8 to an H.264 MP4; returns the path. Sides that are no
    multiple of 16 pixels are padded with their edge pixels (:func:`encoded_size`), not
    stretched."""
    from space_capture.fileio import atomic_path

    path = Path(path)
    # ffmpeg writes beside it, quietly (a failure is one OutputError); renamed when complete
    with atomic_path(path, "video") as tmp:
        writer = imageio.get_writer(
            tmp, fps=fps, codec="libx264", quality=7, macro_block_size=BLOCK, ffmpeg_log_level="quiet"
        )
        with writer:  # (its __enter__ is typed as the base class, without append_data)
            for frame in frames:
                f = np.asarray(frame, dtype=np.uint8)
                w, h = encoded_size(f.shape[1], f.shape[0])
                if (h, w) != f.shape[:2]:
                    f = np.pad(f, ((0, h - f.shape[0]), (0, w - f.shape[1]), (0, 0)), mode="edge")
                writer.append_data(f)
    return path


def read_mp4(path: str | Path) -> np.ndarray:
    """Decode every frame of an MP4 into an array (n, H, W, 3)."""
    return np.stack(list(imageio.mimread(path, memtest=False)))
