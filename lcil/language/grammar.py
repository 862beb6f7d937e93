"""Command grammar (thesis 3.2.2): chunk the tags into V, O and L, then check the order.

Chunks (NLTK ``RegexpParser``, which applies the rules in order: L first, so "the
bin" in "in the bin" is a location, and "all the" before "the", so "all the cups"
is one object):

  L: (IN|TO) DT JJ? (NN|NNS)                  "in the blue bin"
  O: DT JJS? JJ? (NN|NNS) (JJS (L | DT JJ? NN))?  "the red cup", "the cup nearest the bin"
     PDT DT? JJ? NNS                          "all the red cups"
     CD JJ? (NN|NNS)                          "two blue cups"
     PRP                                      "it"
  V: VB RP?                                   "put", "pick up"

A valid command is ``V O (((CC O)* | (CC V O))? L)?``. Beyond the thesis: a
particle after the object ("pick the cup up"), a plural after "the" ("the red
cups"), superlatives ("the leftmost cup") and relations ("the cup nearest the
blue bin").
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

Tagged = list[tuple[str, str]]

_CHUNK_GRAMMAR = r"""
L: {<IN|TO><DT><JJ>?<NN|NNS>}
O: {<PDT><DT>?<JJ>?<NNS>}
   {<DT><JJS>?<JJ>?<NN|NNS><JJS><L>}
   {<DT><JJS>?<JJ>?<NN|NNS><JJS><DT><JJ>?<NN|NNS>}
   {<DT><JJS>?<JJ>?<NN|NNS>}
   {<CD><JJ>?<NN|NNS>}
   {<PRP>}
V: {<VB><RP>?}
"""


class ParseError(ValueError):
    """A command that cannot be turned into sub-tasks; the message says why."""


class CommandSyntaxError(ParseError):
    """The words do not form a command of the grammar."""


@dataclass
class Chunk:
    label: str  # "V", "O", "L", or "" for a word outside any chunk
    tokens: Tagged

    @property
    def words(self) -> list[str]:
        return [w for w, _ in self.tokens]

    @property
    def text(self) -> str:
        return " ".join(self.words)


@dataclass
class Clause:
    """One verb with its objects and, maybe, a location."""

    verb: Chunk
    objects: list[Chunk]
    location: Chunk | None


@functools.lru_cache(maxsize=1)
def _parser():
    import nltk

    return nltk.RegexpParser(_CHUNK_GRAMMAR)


def chunk(tagged: Tagged) -> list[Chunk]:
    """Flat list of top-level chunks and loose words, in sentence order."""
    if not tagged:
        return []
    tree = _parser().parse(tagged)
    items: list[Chunk] = []
    for node in tree:
        if hasattr(node, "label"):
            items.append(Chunk(node.label(), _leaves(node)))
        else:
            items.append(Chunk("", [node]))
    return _attach_trailing_particle(items)


def _leaves(tree) -> Tagged:
    return [leaf for leaf in tree.leaves()]


def _attach_trailing_particle(items: list[Chunk]) -> list[Chunk]:
    """ "pick the cup up": a lone particle after the object joins its verb."""
    out: list[Chunk] = []
    for item in items:
        if (
            item.label == ""
            and item.tokens[0][1] == "RP"
            and len(out) >= 2
            and out[-1].label == "O"
            and out[-2].label == "V"
            and len(out[-2].tokens) == 1
        ):
            out[-2] = Chunk("V", out[-2].tokens + item.tokens)
            continue
        out.append(item)
    return out


# -- validity, with an error that names the word and what was expected -----------------

_EXPECT = {
    "V": "a verb such as 'put' or 'pick up'",
    "O": "an object such as 'the red cup', 'all the cups', 'two blue cups' or 'it'",
    "L": "a location such as 'in the blue bin'",
    "O|V": "another object ('the blue cup') or a verb ('place it in the bin')",
}


def clauses(tagged: Tagged) -> list[Clause]:
    """Check ``V O (((CC O)* | (CC V O))? L)?`` and group the chunks into clauses."""
    items = chunk(tagged)
    if not items:
        raise CommandSyntaxError("empty command: expected " + _EXPECT["V"])
    pos = 0

    def at(i: int) -> Chunk | None:
        return items[i] if i < len(items) else None

    def fail(expected: str, i: int) -> CommandSyntaxError:
        item = at(i)
        before = items[i - 1].words[-1] if i > 0 else None
        where = f"after '{before}'" if before else "at the start"
        if item is None:
            return CommandSyntaxError(f"expected {_EXPECT[expected]} {where}, but the command ends there")
        if item.label == "":
            detail = _diagnose(items, i, expected)
            if detail:
                return CommandSyntaxError(detail)
        return CommandSyntaxError(f"expected {_EXPECT[expected]} {where}, got '{item.text}'")

    def take(label: str) -> Chunk:
        nonlocal pos
        item = at(pos)
        if item is None or item.label != label:
            raise fail(label, pos)
        pos += 1
        return item

    def is_cc(i: int) -> bool:
        item = at(i)
        return item is not None and item.label == "" and item.tokens[0][1] == "CC"

    verb = take("V")
    objects = [take("O")]
    result: list[Clause] = []
    if is_cc(pos):
        pos += 1
        nxt = at(pos)
        if nxt is not None and nxt.label == "V":
            result.append(Clause(verb, objects, None))
            verb, objects = take("V"), [take("O")]
            location = take("L")
        elif nxt is not None and nxt.label == "O":
            objects.append(take("O"))
            while is_cc(pos):
                pos += 1
                objects.append(take("O"))
            location = take("L")
        else:
            raise fail("O|V", pos)
    elif at(pos) is not None and at(pos).label == "L":
        location = take("L")
    else:
        location = None
    if at(pos) is not None:
        extra = at(pos)
        last = items[pos - 1].words[-1]
        if location is None and extra.label == "" and extra.tokens[0][1] in ("IN", "TO"):
            raise fail("L", pos)
        raise CommandSyntaxError(f"unexpected '{extra.text}' after '{last}': the command should end there")
    result.append(Clause(verb, objects, location))
    return result


# Token patterns of each phrase, for saying where a malformed phrase went wrong.
_PHRASES = {
    "O": [
        ["DT", "JJS?", "JJ?", "NN|NNS"],
        ["PDT", "DT?", "JJ?", "NNS"],
        ["CD", "JJ?", "NN|NNS"],
        ["PRP"],
    ],
    "L": [["IN|TO", "DT", "JJ?", "NN|NNS"]],
    "V": [["VB", "RP?"]],
}
_WANT = {
    "DT": "'the'",
    "NN|NNS": "a noun such as 'cup' or 'bin'",
    "NNS": "a plural noun such as 'cups'",
    "IN|TO": "a preposition such as 'in'",
    "VB": "a verb",
    "PRP": "'it'",
    "CD": "a number",
    "PDT": "'all'",
}


def _diagnose(items: list[Chunk], i: int, expected: str) -> str | None:
    """Explain a phrase that failed to chunk: the longest partial match and its break."""
    labels = expected.split("|")
    tokens: Tagged = []
    for item in items[i:]:
        tokens += item.tokens
    best = None
    for label in labels:
        for pattern in _PHRASES.get(label, []):
            matched, k = _match_prefix(pattern, tokens)
            if matched and (best is None or matched > best[0]):
                best = (matched, pattern[k] if k < len(pattern) else None, label)
    if best is None:
        return None
    matched, want, label = best
    phrase = " ".join(w for w, _ in tokens[:matched])
    what = _WANT.get(want or "")
    if not what:
        return None
    got = f"got '{tokens[matched][0]}'" if matched < len(tokens) else "but the command ends there"
    kind = {"O": "object", "L": "location", "V": "verb"}[label]
    return f"in the {kind} '{phrase} ...': after '{tokens[matched - 1][0]}' expected {what}, {got}"


def _match_prefix(pattern: list[str], tokens: Tagged) -> tuple[int, int]:
    """(tokens matched, pattern elements consumed) for the longest matching prefix."""
    t = 0
    for k, element in enumerate(pattern):
        optional = element.endswith("?")
        allowed = element.rstrip("?").split("|")
        if t < len(tokens) and tokens[t][1] in allowed:
            t += 1
        elif not optional:
            return t, k
    return t, len(pattern)
