"""Commands and sub-task instructions in many wordings, each word with its gold tag.

The source work trained its language model on sentences from templates with
synonyms; so does lcil. Every wording here parses back to the same sub-tasks as
its canonical form (tested), and the tags let the tagger be fine-tuned and scored.

A wording is a list of (word, tag) pairs; :func:`surface` makes the text.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lcil.scene.commands import NUMBER_WORDS, Command, ObjectPhrase, SubTask
from lcil.language import vocabulary as V

Tagged = list[tuple[str, str]]


@dataclass(frozen=True)
class Lexicon:
    """Which colours and nouns a generator may use (training vs held-out words)."""

    cup_nouns: tuple[str, ...] = V.CUP_NOUNS
    bin_nouns: tuple[str, ...] = V.BIN_NOUNS
    colors: dict[str, str] | None = None  # scene colour -> word; None: the colour's own name
    plurals: dict[str, str] | None = None

    def color_word(self, color: str) -> str:
        return (self.colors or {}).get(color, color)

    def nouns(self, obj_type: str) -> tuple[str, ...]:
        """The nouns that name ``obj_type`` (the shapes axis's types have no held-out ones)."""
        if obj_type == "cup":
            return self.cup_nouns
        if obj_type == "bin":
            return self.bin_nouns
        return V.TYPE_NOUNS[obj_type]

    def plural(self, noun: str) -> str:
        return (self.plurals or {}).get(noun) or V.NOUNS[noun][0]


DEFAULT_LEXICON = Lexicon()
# Words no training sentence contains: scene colours renamed to unseen colour words,
# unseen nouns. Scoring the tagger on these shows what it does with new words.
HELD_OUT_LEXICON = Lexicon(
    cup_nouns=tuple(n for n, (_, t) in V.HELD_OUT_NOUNS.items() if t == "cup"),
    bin_nouns=tuple(n for n, (_, t) in V.HELD_OUT_NOUNS.items() if t == "bin"),
    colors=dict(zip(V.SCENE_COLORS, V.HELD_OUT_COLORS * 2, strict=False)),
    plurals={n: p for n, (p, _) in V.HELD_OUT_NOUNS.items()},
)


def surface(tagged: Tagged, rng: np.random.Generator | None = None) -> str:
    """The text of a wording; with ``rng``, sometimes capitalised and full-stopped."""
    text = " ".join(w for w, _ in tagged)
    if rng is not None:
        if rng.random() < 0.3:
            text = text[0].upper() + text[1:]
        if rng.random() < 0.3:
            text += "."
    return text


def _pick(rng, options):
    return options[int(rng.integers(len(options)))]


def _adjective(color: str | None, lex: Lexicon, size: str | None = None, rng=None) -> Tagged:
    """The colour adjective, after a size adjective where the words name a size (one of
    its synonyms with ``rng``, else the size class's own name)."""
    sized = [(V.SIZE_SYNONYMS[size][int(rng.integers(len(V.SIZE_SYNONYMS[size])))] if rng is not None else size, "JJ")] if size else []
    return sized + ([(lex.color_word(color), "JJ")] if color else [])


def singular_np(color: str | None, nouns: tuple[str, ...], lex: Lexicon, rng, determiners=("the",), size: str | None = None) -> Tagged:
    determiner = _pick(rng, determiners)
    return [(determiner, "DT"), *_adjective(color, lex, size, rng), (_pick(rng, nouns), "NN")]


def location(color: str | None, lex: Lexicon, rng, prepositions=("in", "into", "inside"), size: str | None = None) -> Tagged:
    prep = _pick(rng, prepositions)
    return [(prep, "TO" if prep == "to" else "IN"), *singular_np(color, lex.bin_nouns, lex, rng, size=size)]


def pick_wording(color: str | None, rng, lex: Lexicon = DEFAULT_LEXICON, obj_type: str = "cup", size: str | None = None) -> Tagged:
    """ "pick up the red cup", "pick the red mug up", "grab the red cup", "take the big block", ..."""
    np_ = singular_np(color, lex.nouns(obj_type), lex, rng, size=size)
    form = int(rng.integers(3))
    if form == 0:
        return [("pick", "VB"), ("up", "RP"), *np_]
    if form == 1:
        return [("pick", "VB"), *np_, ("up", "RP")]
    return [(_pick(rng, ("grab", "take", "lift", "grasp", "get")), "VB"), *np_]


def place_wording(color: str | None, rng, lex: Lexicon = DEFAULT_LEXICON, size: str | None = None) -> Tagged:
    """ "place it in the blue bin", "drop it into the blue box", "put it in the big bin", ..."""
    verb = _pick(rng, ("place", "put", "drop", "set", "release", "lower"))
    return [(verb, "VB"), ("it", "PRP"), *location(color, lex, rng, size=size)]


def subtask_wording(subtask: SubTask, rng, lex: Lexicon = DEFAULT_LEXICON) -> Tagged:
    p = subtask.phrase
    if subtask.action == "pick":
        return pick_wording(p.color, rng, lex, p.type, p.size)
    return place_wording(p.color, rng, lex, p.size)


def canonical_wording(subtask: SubTask) -> Tagged:
    """The canonical instruction ("pick up the red cup") with its tags."""
    p = subtask.phrase
    adjectives = _adjective(p.color, DEFAULT_LEXICON, p.size)
    if subtask.action == "pick":
        return [("pick", "VB"), ("up", "RP"), ("the", "DT"), *adjectives, (p.type, "NN")]
    return [("place", "VB"), ("it", "PRP"), ("in", "IN"), ("the", "DT"), *adjectives, ("bin", "NN")]


def _cups_np(phrase: ObjectPhrase, rng, lex: Lexicon) -> Tagged:
    noun = _pick(rng, lex.nouns(phrase.type))
    adj = _adjective(phrase.color, lex, phrase.size, rng)
    if phrase.count is None:  # all of them
        form = int(rng.integers(4))
        if form == 0:
            return [("all", "PDT"), ("the", "DT"), *adj, (lex.plural(noun), "NNS")]
        if form == 1:
            return [("all", "PDT"), *adj, (lex.plural(noun), "NNS")]
        if form == 2:
            return [(_pick(rng, ("every", "each")), "DT"), *adj, (noun, "NN")]
        return [("the", "DT"), *adj, (lex.plural(noun), "NNS")]
    word = NUMBER_WORDS[phrase.count] if rng.random() < 0.8 else str(phrase.count)
    return [(word, "CD"), *adj, (noun if phrase.count == 1 else lex.plural(noun), "NN" if phrase.count == 1 else "NNS")]


def command_wording(command: Command, rng, lex: Lexicon = DEFAULT_LEXICON) -> Tagged:
    """A sorting or kitting command: "move all red mugs into the blue box", ..."""
    verb = _pick(rng, ("put", "place", "move", "drop", "transfer", "bring", "set"))
    words: Tagged = [(verb, "VB")]
    for k, phrase in enumerate(command.cups):
        if k:
            words.append(("and", "CC"))
        words += _cups_np(phrase, rng, lex)
    preps = ("in", "into", "inside", "to") if verb in ("move", "bring", "transfer") else ("in", "into", "inside")
    return words + location(command.bin.color, lex, rng, preps, size=command.bin.size)


def canonical_command_wording(command: Command) -> Tagged:
    """Tags of ``command.text`` ("put all the red cups in the blue bin")."""
    words: Tagged = [("put", "VB")]
    for k, p in enumerate(command.cups):
        if k:
            words.append(("and", "CC"))
        adj = _adjective(p.color, DEFAULT_LEXICON, p.size)
        plural = V.NOUNS[p.type][0]
        if p.count is None:
            words += [("all", "PDT"), ("the", "DT"), *adj, (plural, "NNS")]
        else:
            words += [(NUMBER_WORDS[p.count], "CD"), *adj, (p.type if p.count == 1 else plural, "NN" if p.count == 1 else "NNS")]
    return words + [("in", "IN"), ("the", "DT"), *_adjective(command.bin.color, DEFAULT_LEXICON, command.bin.size), ("bin", "NN")]


def pick_and_place_wording(cup_color: str | None, bin_color: str | None, rng, lex: Lexicon = DEFAULT_LEXICON) -> Tagged:
    """Two clauses: "pick up the red cup and place it in the blue bin" (V O CC V O L)."""
    return [*pick_wording(cup_color, rng, lex), ("and", "CC"), *place_wording(bin_color, rng, lex)]


def spatial_pick_wording(superlative: str, color: str | None, rng, lex: Lexicon = DEFAULT_LEXICON) -> Tagged:
    """ "pick up the leftmost red cup" (beyond the thesis: position words)."""
    verb = _pick(rng, (("pick", "up"), ("grab", None), ("take", None)))
    words: Tagged = [(verb[0], "VB")] + ([(verb[1], "RP")] if verb[1] else [])
    return words + [("the", "DT"), (superlative, "JJS"), *_adjective(color, lex), (_pick(rng, lex.cup_nouns), "NN")]


def relation_put_wording(color: str | None, ref_color: str | None, bin_color: str | None, rng, lex: Lexicon = DEFAULT_LEXICON) -> Tagged:
    """ "put the cup nearest the green bin in the red bin" (a relation to another object)."""
    relation = _pick(rng, ("nearest", "closest", "farthest"))
    ref: Tagged = [("to", "TO")] if relation == "closest" or rng.random() < 0.3 else []
    if relation == "farthest":
        ref = [("from", "IN")]
    return [
        (_pick(rng, ("put", "place", "move")), "VB"),
        *singular_np(color, lex.cup_nouns, lex, rng),
        (relation, "JJS"),
        *ref,
        *singular_np(ref_color, lex.bin_nouns, lex, rng),
        *location(bin_color, lex, rng),
    ]


def paraphrase_subtask(subtask: SubTask, rng: np.random.Generator) -> str:
    """A recorder label: one of the wordings of the sub-task's instruction."""
    return surface(subtask_wording(subtask, rng))
