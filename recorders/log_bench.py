"""``lcil bench logs``: what the MCAP logs cost and lose, per format.

Records the same episodes into scratch folders once per format (camera channel H.264
or raw rgb8; messages JSON or ROS 2 CDR) and reports bytes per frame of each against
the dataset's mp4, the recording time, the writer's own time per frame (the logs
read back and written again), and how far a dataset converted from the H.264 logs
lies from the one recorded directly (PSNR of the decoded video frames).
"""

from __future__ import annotations

import tempfile
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from lcil.demos.rollout import DemoSettings
from recorders.convert import convert
from recorders.record import RecordRequest, record


FORMATS = (("h264", "json"), ("raw", "json"), ("h264", "ros2"), ("raw", "ros2"))


@dataclass(frozen=True)
class LogFormatRow:
    log_images: str
    log_encoding: str
    frames: int
    log_bytes_per_frame: float
    mp4_bytes_per_frame: float
    seconds: float
    write_ms_per_frame: float

    @property
    def ratio_to_mp4(self) -> float:
        return self.log_bytes_per_frame / self.mp4_bytes_per_frame


def _bytes(folder: Path, pattern: str) -> int:
    return sum(p.stat().st_size for p in folder.glob(pattern))


def psnr(a: np.ndarray, b: np.ndarray, peak: float) -> float:
    mse = float(((a.astype(np.float64) - b.astype(np.float64)) ** 2).mean())
    return float("inf") if mse == 0 else 10 * float(np.log10(peak**2 / mse))


def bench_logs(episodes: int = 60, workers: int = 2, settings: DemoSettings | None = None, samples: int = 60) -> dict:
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    settings = settings or DemoSettings()
    rows, converted_psnr = [], None
    with tempfile.TemporaryDirectory(prefix="lcil-bench-logs-") as tmp:
        for fmt, encoding in FORMATS:
            out = Path(tmp) / f"{fmt}-{encoding}" / "lcil" / "data"
            start = time.perf_counter()
            record(RecordRequest(out=out, episodes=episodes, seed=0, workers=workers, settings=settings,
                                 log_images=fmt, log_encoding=encoding, progress=False))
            seconds = time.perf_counter() - start
            frames = LeRobotDataset("lcil/data", root=out, video_backend="pyav").num_frames
            logs = out.with_name("data.mcap")
            rows.append(LogFormatRow(fmt, encoding, frames, _bytes(logs, "scene-*.mcap") / frames,
                                     _bytes(out / "videos", "**/*.mp4") / frames, round(seconds, 1),
                                     _write_ms_per_frame(logs, fmt, encoding, Path(tmp) / "rewrite.mcap")))
            if (fmt, encoding) == ("h264", "json"):
                again = Path(tmp) / "converted" / "lcil" / "data"
                convert([logs], again)
                a = LeRobotDataset("lcil/data", root=out, video_backend="pyav")
                b = LeRobotDataset("lcil/data", root=again, video_backend="pyav")
                picks = np.linspace(0, len(a) - 1, min(samples, len(a))).round().astype(int)
                key = "observation.images.top"
                converted_psnr = float(np.mean([psnr(a[int(i)][key].numpy(), b[int(i)][key].numpy(), 1.0) for i in picks]))
    return {"rows": [{**asdict(r), "ratio_to_mp4": r.ratio_to_mp4} for r in rows], "converted_psnr_db": converted_psnr}


def _write_ms_per_frame(logs: Path, images: str, encoding: str, scratch: Path) -> float:
    """The log writer alone (H.264 encoding included): each log read back and written again."""
    from recorders.mcap_log import read_log, write_log

    seconds, frames = 0.0, 0
    for path in sorted(logs.glob("scene-*.mcap")):
        rec, settings = read_log(path)
        start = time.perf_counter()
        write_log(rec, scratch, settings=settings, origin_ns=0, images=images, encoding=encoding)
        seconds += time.perf_counter() - start
        frames += sum(ep.length for ep in rec.episodes)
    return round(1e3 * seconds / max(frames, 1), 3)


def markdown(result: dict) -> str:
    lines = [
        "| log images | messages | frames | log bytes/frame | mp4 bytes/frame | log / mp4 | writer ms/frame | recording s |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in result["rows"]:
        lines.append(
            f"| {r['log_images']} | {r['log_encoding']} | {r['frames']} | {r['log_bytes_per_frame']:.0f} | "
            f"{r['mp4_bytes_per_frame']:.0f} | {r['ratio_to_mp4']:.2f} | {r['write_ms_per_frame']:.2f} | {r['seconds']:.1f} |"
        )
    lines.append("")
    lines.append(f"Dataset converted from the H.264 logs against the one recorded directly: "
                 f"mean PSNR {result['converted_psnr_db']:.1f} dB over the sampled frames.")
    return "\n".join(lines)
