"""Rollout videos with the command and the current sub-task written on them (thesis fig. 4-3)."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np


def overlay(frame: np.ndarray, command: str, subtask: str) -> np.ndarray:
    img = np.ascontiguousarray(frame[..., ::-1])  # BGR for OpenCV
    h = img.shape[0]
    scale = max(0.35, h / 600)
    for k, text in enumerate((command, subtask)):
        y = int((k + 1) * 16 * scale / 0.4)
        cv2.putText(img, text, (6, y), cv2.FONT_HERSHEY_SIMPLEX, scale, (0, 0, 0), 3, cv2.LINE_AA)
        cv2.putText(img, text, (6, y), cv2.FONT_HERSHEY_SIMPLEX, scale, (255, 255, 255), 1, cv2.LINE_AA)
    return img[..., ::-1]


def write_video(outcome, path: Path, fps: int = 10) -> Path | None:
    """An H.264 mp4 of the recorded frames, or None when nothing was recorded."""
    import av

    if not outcome.frames:
        return None
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    h, w = outcome.frames[0].shape[:2]
    with av.open(str(path), "w") as container:
        stream = container.add_stream("libx264", rate=fps, options={"preset": "veryfast", "crf": "23"})
        stream.width, stream.height, stream.pix_fmt = w - w % 2, h - h % 2, "yuv420p"
        for frame, label in zip(outcome.frames, outcome.frame_labels, strict=True):
            img = overlay(frame, outcome.command, label)[: h - h % 2, : w - w % 2]
            for packet in stream.encode(av.VideoFrame.from_ndarray(np.ascontiguousarray(img), format="rgb24")):
                container.mux(packet)
        for packet in stream.encode():
            container.mux(packet)
    return path
