"""H.264 for the logs' camera channel (``foxglove.CompressedVideo``), through PyAV.

One stream per command log, in frame order: one access unit (Annex B, parameter
sets repeated at every keyframe) per message, no B-frames, so each message decodes
as it arrives and a viewer can start at any keyframe, every ``KEYFRAME_SECONDS``.
The encoder settings are the dataset video's (x264 veryfast, CRF 23, 4:2:0), so
a log converts back to a dataset within that codec's loss; x264 on one thread is
deterministic, so the same seed still gives the same log content.
"""

from __future__ import annotations

import fractions

import numpy as np

LOG_IMAGE_FORMATS = ("h264", "raw")
DEFAULT_LOG_IMAGES = "h264"
KEYFRAME_SECONDS = 2
CRF = 23


class VideoLogError(ValueError):
    """Frames that cannot be encoded, or units that do not decode, as H.264."""


def log_image_format(requested: str | None, height: int, width: int) -> str:
    """H.264 by default; raw rgb8 for odd image sides (4:2:0 needs even ones) or when asked."""
    if requested is not None and requested not in LOG_IMAGE_FORMATS:
        raise VideoLogError(f"log images must be one of {', '.join(LOG_IMAGE_FORMATS)}; got {requested!r}")
    odd = height % 2 or width % 2
    if requested == "h264" and odd:
        raise VideoLogError(f"H.264 log images need even image sides; got {height}x{width} (use --log-images raw)")
    if requested is None:
        return "raw" if odd else DEFAULT_LOG_IMAGES
    return requested


def encode_h264(frames: np.ndarray, fps: int) -> list[bytes]:
    """(N, H, W, 3) uint8 RGB frames -> N H.264 access units."""
    import av

    frames = np.asarray(frames)
    if frames.ndim != 4 or frames.shape[-1] != 3 or frames.dtype != np.uint8:
        raise VideoLogError(f"expected (N, H, W, 3) uint8 frames; got {frames.shape} {frames.dtype}")
    if not len(frames):
        return []
    height, width = frames.shape[1:3]
    gop = max(1, KEYFRAME_SECONDS * fps)
    ctx = av.CodecContext.create("libx264", "w")
    ctx.width, ctx.height, ctx.pix_fmt = width, height, "yuv420p"
    ctx.time_base, ctx.framerate = fractions.Fraction(1, fps), fractions.Fraction(fps, 1)
    ctx.gop_size, ctx.max_b_frames = gop, 0
    ctx.options = {
        "crf": str(CRF),
        "preset": "veryfast",
        "tune": "zerolatency",  # no look-ahead: one unit out per frame in
        "threads": "1",
        "x264-params": f"keyint={gop}:min-keyint={gop}:scenecut=0:repeat-headers=1",
    }
    units = []
    for i, frame in enumerate(frames):
        picture = av.VideoFrame.from_ndarray(np.ascontiguousarray(frame), format="rgb24")
        picture.pts = i
        packets = ctx.encode(picture)
        if len(packets) != 1:
            raise VideoLogError(f"the encoder gave {len(packets)} units for frame {i}; expected one")
        units.append(bytes(packets[0]))
    if ctx.encode(None):
        raise VideoLogError("the encoder held frames back")
    return units


def decode_h264(units: list[bytes]) -> np.ndarray:
    """H.264 access units, from a keyframe on -> (N, H, W, 3) uint8 RGB frames."""
    import av

    ctx = av.CodecContext.create("h264", "r")
    frames = []
    try:
        for unit in units:
            frames += [f.to_ndarray(format="rgb24") for f in ctx.decode(av.Packet(unit))]
        frames += [f.to_ndarray(format="rgb24") for f in ctx.decode(None)]
    except av.error.FFmpegError as exc:
        raise VideoLogError(f"H.264 units do not decode: {exc}") from exc
    if len(frames) != len(units):
        raise VideoLogError(f"{len(units)} H.264 units decoded to {len(frames)} frames")
    return np.stack(frames) if frames else np.zeros((0, 0, 0, 3), np.uint8)
