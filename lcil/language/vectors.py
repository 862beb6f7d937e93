"""Sentence input for the policy (thesis 3.2.3): an instruction as a 15 x 50 matrix.

Each word becomes its GloVe 6B 50-d vector; the matrix has one row per word, up to
15, zero rows after the last word. A word GloVe does not have is *unknown*: its row
is zero, and it is reported (returned, counted, and logged once per word) rather
than silently dropped.
"""

from __future__ import annotations

import logging
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lcil.language.paths import vectors_path
from lcil.language.tagger import normalise

MAX_WORDS = 15
DIM = 50
# Instructions whose matrices are kept: a training run reads a few hundred distinct
# texts tens of thousands of times; a long-running runner is bounded by this.
CACHED_INSTRUCTIONS = 4096

_log = logging.getLogger(__name__)


class VectorsMissing(RuntimeError):
    """The cut GloVe file has not been built; ``lcil setup`` (run by make) builds it."""


class InstructionTooLong(ValueError):
    """More words than the sentence matrix holds."""


@dataclass(frozen=True)
class Encoded:
    matrix: np.ndarray  # (MAX_WORDS, DIM) float32, zero rows after ``length``
    length: int  # words in the instruction
    unknown: tuple[str, ...]  # words without a vector (their rows are zero)


class WordVectors:
    """GloVe vectors for the project's vocabulary, loaded from ``lcil setup``'s file."""

    def __init__(self, words: np.ndarray, vectors: np.ndarray):
        if vectors.shape != (len(words), DIM):
            raise ValueError(f"expected {len(words)} x {DIM} vectors, got {vectors.shape}")
        self.index = {str(w): i for i, w in enumerate(words)}
        self.vectors = np.asarray(vectors, dtype=np.float32)
        self.unknown_counts: Counter[str] = Counter()
        self._encoded: dict[str, Encoded] = {}

    @classmethod
    def load(cls, path: Path | None = None) -> WordVectors:
        path = Path(path or vectors_path())
        if not path.is_file():
            raise VectorsMissing(f"word vectors not found at {path}; run 'lcil setup' (make does)")
        with np.load(path) as data:
            return cls(data["words"], data["vectors"])

    def __len__(self) -> int:
        return len(self.index)

    def __contains__(self, word: str) -> bool:
        return word in self.index

    def encode(self, instruction: str) -> Encoded:
        """The instruction's words (as the parser normalises them) as a 15 x 50 matrix
        (read-only: the same instruction gives the same array)."""
        enc = self._encoded.get(instruction)
        if enc is None:
            enc = self._encode(instruction)
            if len(self._encoded) < CACHED_INSTRUCTIONS:
                self._encoded[instruction] = enc
        for w in enc.unknown:
            if not self.unknown_counts[w]:
                _log.warning("no word vector for %r (row left zero)", w)
            self.unknown_counts[w] += 1
        return enc

    def _encode(self, instruction: str) -> Encoded:
        words = normalise(instruction)
        if len(words) > MAX_WORDS:
            raise InstructionTooLong(
                f"{len(words)} words in {instruction!r}; the sentence matrix holds {MAX_WORDS}"
            )
        matrix = np.zeros((MAX_WORDS, DIM), dtype=np.float32)
        unknown = []
        for k, w in enumerate(words):
            i = self.index.get(w)
            if i is None:
                unknown.append(w)
            else:
                matrix[k] = self.vectors[i]
        matrix.flags.writeable = False
        return Encoded(matrix, len(words), tuple(unknown))

    def encode_batch(self, instructions: list[str]) -> tuple[np.ndarray, np.ndarray]:
        """(B, 15, 50) matrices and (B,) lengths."""
        encoded = [self.encode(t) for t in instructions]
        return np.stack([e.matrix for e in encoded]), np.array([e.length for e in encoded], dtype=np.int64)
