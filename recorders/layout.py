"""Where a recorded dataset and its companions live on disk, and who may write them.

For a dataset root ``datasets/lcil/pick_place``:

  pick_place/          the LeRobot dataset; only ever replaced whole (see ``swap_in``)
  pick_place.mcap/     one MCAP log per recorded command: the raw record and the journal
  pick_place.staging/  shards and merges in progress; removed when a run completes
"""

from __future__ import annotations

import errno
import fcntl
import json
import os
import shutil
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path


class RecordError(RuntimeError):
    """A recording request that cannot be carried out; the message says why."""


def display_path(path: Path) -> str:
    """``path`` as the user would type it here: relative to the working folder where it lies below it."""
    try:
        return str(Path(path).relative_to(Path.cwd()))
    except ValueError:
        return str(path)


@dataclass(frozen=True)
class DatasetLayout:
    root: Path

    @classmethod
    def at(cls, root: str | Path) -> DatasetLayout:
        return cls(Path(root).expanduser().absolute())

    @property
    def mcap_dir(self) -> Path:
        return self.root.with_name(self.root.name + ".mcap")

    @property
    def staging(self) -> Path:
        return self.root.with_name(self.root.name + ".staging")

    @property
    def previous(self) -> Path:
        return self.staging / "previous"

    @property
    def runs_file(self) -> Path:
        return self.mcap_dir / "runs.jsonl"

    def runs(self) -> list[dict]:
        """Every run that wrote this dataset (recordings, conversions), oldest first."""
        if not self.runs_file.exists():
            return []
        return [json.loads(line) for line in self.runs_file.read_text().splitlines() if line.strip()]

    def add_run(self, entry: dict) -> None:
        with open(self.runs_file, "a") as f:
            f.write(json.dumps(entry) + "\n")

    def shard(self, name: str) -> Path:
        return self.staging / "shards" / name

    def is_dataset(self) -> bool:
        return (self.root / "meta" / "info.json").is_file()

    def info(self) -> dict:
        return json.loads((self.root / "meta" / "info.json").read_text())

    def check_writable(self) -> None:
        """Fail early, before any work, if the folders cannot be created or written."""
        parent = self.root.parent
        try:
            parent.mkdir(parents=True, exist_ok=True)
            probe = parent / f".{self.root.name}.write-test-{os.getpid()}"
            probe.write_text("")
            probe.unlink()
        except OSError as exc:
            raise RecordError(f"cannot write to the output folder {parent}: {exc.strerror or exc}") from exc
        if self.root.exists() and not self.root.is_dir():
            raise RecordError(f"output {self.root} exists and is not a folder")
        if self.root.is_dir() and not self.is_dataset() and any(self.root.iterdir()):
            raise RecordError(
                f"output {self.root} exists, is not empty and is not a LeRobot dataset (no meta/info.json); "
                "choose another --out"
            )

    @contextmanager
    def lock(self) -> Iterator[None]:
        """Exclusive right to change this dataset; a second recorder fails at once."""
        self.mcap_dir.mkdir(parents=True, exist_ok=True)
        with open(self.mcap_dir / ".lock", "w") as handle:
            try:
                fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError as exc:
                if exc.errno in (errno.EAGAIN, errno.EACCES):
                    raise RecordError(f"another recorder is writing {self.root}; wait for it to finish") from exc
                raise
            try:
                yield
            finally:
                fcntl.flock(handle, fcntl.LOCK_UN)

    def recover_swap(self) -> None:
        """Finish or undo a swap that a kill interrupted, then drop stale staging."""
        if self.previous.exists() and not self.root.exists():
            os.replace(self.previous, self.root)  # killed between the two renames: undo
        if self.staging.exists():
            shutil.rmtree(self.staging)
        for tmp in self.mcap_dir.glob(".*.tmp") if self.mcap_dir.exists() else []:
            tmp.unlink()  # a log a kill interrupted mid-write: its command was in flight

    def swap_in(self, new_root: Path) -> None:
        """Replace the dataset with ``new_root`` by two renames.

        A kill between them leaves the old dataset at ``previous``, which
        :meth:`recover_swap` puts back; readers never see a half-written dataset.
        """
        if self.root.exists():
            os.replace(self.root, self.previous)
        os.replace(new_root, self.root)
        if self.previous.exists():
            shutil.rmtree(self.previous)
