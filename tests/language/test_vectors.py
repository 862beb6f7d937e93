"""GloVe sentence matrices (thesis 3.2.3)."""

import numpy as np
import pytest

from lcil.language.setup_data import GLOVE_TOP_WORDS, project_words
from lcil.language.vectors import DIM, MAX_WORDS, InstructionTooLong, VectorsMissing, WordVectors


@pytest.fixture(scope="module")
def vectors():
    return WordVectors.load()


def test_cut_vocabulary_holds_the_project_words_and_the_thesis_30k(vectors):
    assert GLOVE_TOP_WORDS <= len(vectors) <= GLOVE_TOP_WORDS + len(project_words())
    for w in project_words():
        assert w in vectors, w


def test_vectors_are_real_glove(vectors):
    def v(w):
        return vectors.vectors[vectors.index[w]]

    def cos(a, b):
        return float(v(a) @ v(b) / np.linalg.norm(v(a)) / np.linalg.norm(v(b)))

    assert cos("red", "blue") > cos("red", "bin")  # colours sit together
    assert cos("two", "three") > 0.95
    # The first row of glove.6B.50d.txt: "the 0.418 0.24968 -0.41242 0.1217 ..."
    assert np.allclose(v("the")[:4], [0.418, 0.24968, -0.41242, 0.1217])


def test_instruction_becomes_a_15_by_50_matrix(vectors):
    enc = vectors.encode("Pick up the red cup.")
    assert enc.matrix.shape == (MAX_WORDS, DIM) and enc.matrix.dtype == np.float32
    assert enc.length == 5 and enc.unknown == ()
    assert np.array_equal(enc.matrix[3], vectors.vectors[vectors.index["red"]])
    assert not enc.matrix[5:].any()


def test_unknown_words_are_reported_and_counted(vectors, caplog):
    enc = vectors.encode("pick up the zorblax cup")
    assert enc.unknown == ("zorblax",)
    assert not enc.matrix[3].any()
    vectors.encode("grab the zorblax")
    assert vectors.unknown_counts["zorblax"] == 2
    assert sum("zorblax" in r.message for r in caplog.records) == 1  # warned once


def test_a_repeated_instruction_reads_the_same_read_only_matrix_and_counts_again(vectors):
    # A training run encodes the same few hundred texts every step: kept, not rebuilt.
    first = vectors.encode("put the quorbic cup in the bin")
    again = vectors.encode("put the quorbic cup in the bin")
    assert np.array_equal(first.matrix, again.matrix) and again.unknown == ("quorbic",)
    assert vectors.unknown_counts["quorbic"] == 2
    with pytest.raises(ValueError, match="read-only"):
        again.matrix[0, 0] = 1.0
    mats, _ = vectors.encode_batch(["put the quorbic cup in the bin"] * 2)
    mats[0, 0, 0] = 1.0  # a batch is the caller's own copy
    assert vectors.encode("put the quorbic cup in the bin").matrix[0, 0] != 1.0
    fresh = WordVectors(np.array(list(vectors.index)), vectors.vectors).encode("put the quorbic cup in the bin")
    assert np.array_equal(fresh.matrix, first.matrix)


def test_too_long_and_batch(vectors):
    with pytest.raises(InstructionTooLong, match="16 words"):
        vectors.encode(" ".join(["cup"] * 16))
    mats, lengths = vectors.encode_batch(["pick up the cup", "place it in the blue bin"])
    assert mats.shape == (2, MAX_WORDS, DIM) and lengths.tolist() == [4, 6]


def test_missing_file_is_a_clear_error(tmp_path):
    with pytest.raises(VectorsMissing, match="lcil setup"):
        WordVectors.load(tmp_path / "nope.npz")
