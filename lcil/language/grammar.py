"""Command grammar (thesis 3.2.2): chunk the tags into V, O and L, then check the order.

Chunks (NLTK ``RegexpParser``, which applies the stages in order: L first, so "the
bin" in "in the bin" is a location, and "all the" before "the", so "all the cups"
is one object):

  F: MD PRP UH* | UH+                           "can you (please)", "please", "thanks"
  M: (IN|TO) DT JJ-MATCH (NN|NNS)               "into the matching bin" (and the other
     "bin of its colour", "their bins" forms below)
  B: IN-BY PRP$? NN-COLOR                       "by (their) colour"
  L: (IN|TO) DT JJS? JJ? (NN|NNS)               "in the blue bin", "in the largest bin"
  O: DT JJS? JJ? (NN|NNS) (JJS (L | DT JJ? NN))?  "the red cup", "the cup nearest the bin"
     PDT DT? JJ? NNS                            "all the red cups"
     (DT|PDT|CD)* JJ (CC (DT|CD)? JJ)+ (NN|NNS)   "the green and yellow cups"
     CD JJ? (NN|NNS)                            "two blue cups", "the two blue cups"
     PDT? DT? NN-REST | DT JJ-REST NNS          "the rest", "the other cups" (what is left)
     (PDT|DT|CD) IN-PART (DT JJ? NNS | PRP)     "all of the cups", "two of them", "each of the red mugs"
     PDT DT? CD JJ? NNS | PRP PDT               "all three cups", "them all"
     JJ? NNS                                    "red cups" (a bare plural: all of them)
     PRP | NN-ALL RB-ELSE? | PDT                "it", "everything (else)", "all" (before "but")
  Q: WDT VBZ-BE JJ                              "that is green" (the object's colour)
     and O: (DT|CD) NN IN-OF DT NN-COLOR        "a cup of each colour"
  X: IN-EXC+ (O (CC O)* | JJ (CC JJ)*)         "except the blue ones", "but the red cup and the green one", "excluding red"
     WDT VBZ-BE RB-NOT+ JJ (CC JJ)*             "that are not red" (and O: "the non-red cups")
  V: VB RP?                                     "put", "pick up"

A command is ``clause (CC clause)*`` with frame words (F) allowed before, after and
between clauses; a clause is ``V? O X* (CC O X*)* (L | M)? X* B?`` and only the
first must have its verb ("put the blue cup in the red bin and the yellow cup in the
green bin"); a clause without verb or location goes where the one before it went
("... into the bin, then the red cup"); an exclusion after the location belongs to
the last object ("put every cup in the bin except the red one"). Beyond the thesis: a particle after the object ("pick the cup up"), a plural
after "the" ("the red cups"), superlatives ("the leftmost cup"), relations ("the cup
nearest the blue bin"), politeness, coordinated colours, several destinations,
sorting by colour and exclusion. The parser gives each clause its meaning.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

Tagged = list[tuple[str, str]]

_CHUNK_GRAMMAR = r"""
F: {<MD><PRP><UH>*}
   {<UH>+}
M: {<IN|TO><DT>?<JJ-MATCH><NN|NNS>}
   {<IN|TO><DT>?<NN|NNS><WDT><VBZ-MATCH><PRP\$|DT>?<JJ-SAME>?<NN-COLOR>}
   {<IN|TO><DT>?<NN|NNS><IN-OF><PRP\$|DT>?<JJ-SAME|JJ-MATCH>?<NN-COLOR>}
   {<IN|TO><DT>?<NN|NNS><JJ-MATCH><PRP\$><NN-COLOR>}
   {<IN|TO><DT>?<JJ-SAME><NN-COLOR><NN|NNS>}
   {<IN|TO><PRP\$><JJ-MATCH|NN-COLOR>?<NN|NNS>}
B: {<IN-BY><PRP\$>?<NN-COLOR>}
L: {<IN|TO><DT><JJS>?<JJ>?<NN|NNS>}
O: {<DT|CD><NN|NNS><IN-OF><DT><NN-COLOR>}
   {<PDT>?<DT>?<RB-NOT><JJ><NN|NNS>}
   {<PDT>?<DT>?<NN-REST>}
   {<PDT>?<DT><JJ-REST><JJ>?<NN|NNS>}
   {<NN-ALL><RB-ELSE>?}
   {<PDT|DT|CD><IN-PART><DT><JJ>?<NNS>}
   {<PDT|DT|CD><IN-PART><PRP>}
   {<PRP><PDT>}
   {<PDT><DT>?<CD><JJ>?<NNS>}
   {<DT><CD><JJ>?<NN|NNS>}
   {<DT|PDT|CD>*<JJ>(<CC><DT|CD>?<JJ>)+<NN|NNS>}
   {<PDT><DT>?<JJ>?<NNS>}
   {<DT><JJS>?<JJ>?<NN|NNS><JJS><L>}
   {<DT><JJS>?<JJ>?<NN|NNS><JJS><DT><JJ>?<NN|NNS>}
   {<DT><JJS>?<JJ>?<NN|NNS>}
   {<CD><JJ>?<NN|NNS>}
   {<JJ>?<NNS>}
   {<PRP>}
   {<NN-ALL>}
   {<PDT>}<IN-EXC>
Q: {<WDT><VBZ-BE><JJ>}
X: {<IN-EXC>+<O>(<CC><O>)*}
   {<IN-EXC>+<JJ>(<CC><JJ>)*}
   {<WDT><VBZ-BE><RB-NOT>+<JJ>(<CC><JJ>)*}
V: {<VB><RP>?}
"""


class ParseError(ValueError):
    """A command that cannot be turned into sub-tasks; the message says why."""


class CommandSyntaxError(ParseError):
    """The words do not form a command of the grammar."""


@dataclass
class Chunk:
    label: str  # "V", "O", "L", "M", "B", "X", "F", or "" for a word outside any chunk
    tokens: Tagged
    exclusions: list[Chunk] = field(default_factory=list)  # an object's "except ..." phrases (X)

    @property
    def words(self) -> list[str]:
        return [w for w, _ in self.tokens]

    @property
    def text(self) -> str:
        """The chunk's words as typed, a size word the parser bound to its noun
        (``spoken``, ``lead`` words ahead of it) put back in its place, after the
        determiners where the chunk is one part of a split phrase."""
        words: list[str] = []
        first = next((k for k, (_, t) in enumerate(self.tokens) if t not in ("DT", "PDT", "CD")), 0)
        for w in self.words:
            words.append(w)
            spoken = getattr(w, "spoken", None)
            if spoken:
                words.insert(max(len(words) - 1 - w.lead, first), spoken)
        return " ".join(words)


@dataclass
class Clause:
    """One verb with its objects and, maybe, a location.

    ``verb`` is None where the clause shares the previous one's verb ("... and the
    yellow cup in the green bin"); ``location`` is an L chunk (one bin) or an M chunk
    (each cup's own bin); ``by_color`` marks "by colour".
    """

    verb: Chunk | None
    objects: list[Chunk]
    location: Chunk | None
    by_color: bool = False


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
    """Check ``clause (CC clause)*`` (see the module docstring) and group the chunks."""
    items = _without_frames(chunk(tagged))
    if not items:
        raise CommandSyntaxError("empty command: expected " + _EXPECT["V"])
    pos = 0

    def at(i: int) -> Chunk | None:
        return items[i] if i < len(items) else None

    def label(i: int) -> str | None:
        item = at(i)
        return None if item is None else item.label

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

    def take(wanted: str) -> Chunk:
        nonlocal pos
        if label(pos) != wanted:
            raise fail(wanted, pos)
        pos += 1
        return items[pos - 1]

    def take_object() -> Chunk:
        nonlocal pos
        obj = take("O")
        while label(pos) in ("X", "Q"):  # "except the blue ones", "that is green"
            obj.exclusions.append(items[pos])
            pos += 1
        return obj

    def is_cc(i: int) -> bool:
        item = at(i)
        return item is not None and item.label == "" and item.tokens[0][1] == "CC"

    result: list[Clause] = []
    verb: Chunk | None = take("V")
    while True:
        objects = [take_object()]
        while is_cc(pos) and label(pos + 1) == "O":
            pos += 1
            objects.append(take_object())
        location, by_color = None, False
        if label(pos) == "B":
            pos, by_color = pos + 1, True
        if label(pos) in ("L", "M"):
            location = items[pos]
            pos += 1
        while location is not None and label(pos) == "X":  # "every cup in the bin except the red one"
            objects[-1].exclusions.append(items[pos])
            pos += 1
        if label(pos) == "B" and not by_color:
            pos, by_color = pos + 1, True
        while by_color and label(pos) == "X":  # "sort the cups by colour except the red ones"
            objects[-1].exclusions.append(items[pos])
            pos += 1
        result.append(Clause(verb, objects, location, by_color))
        if at(pos) is None:
            return result
        if is_cc(pos) and label(pos + 1) == "V":
            pos += 1
            verb = take("V")
            continue
        if is_cc(pos) and label(pos + 1) == "O" and (location is not None or result[-1].verb is None):
            pos += 1
            verb = None  # "... and the yellow cup in the green bin": the same verb
            continue
        if is_cc(pos):
            raise fail("O|V", pos + 1)
        extra = at(pos)
        last = items[pos - 1].words[-1]
        if location is None and extra.label == "" and extra.tokens[0][1] in ("IN", "TO"):
            raise fail("L", pos)
        raise CommandSyntaxError(f"unexpected '{extra.text}' after '{last}': the command should end there")


def _without_frames(items: list[Chunk]) -> list[Chunk]:
    """Drop the frame words (F) and the "and" they leave at either end or doubled."""
    out: list[Chunk] = []
    for item in items:
        if item.label == "F":
            continue
        if item.label == "" and item.tokens[0][1] == "CC" and (not out or (out[-1].label == "" and out[-1].tokens[0][1] == "CC")):
            continue
        out.append(item)
    while out and out[-1].label == "" and out[-1].tokens[0][1] == "CC":
        out.pop()
    return out


# Token patterns of each phrase, for saying where a malformed phrase went wrong.
_PHRASES = {
    "O": [
        ["DT", "JJS?", "JJ?", "NN|NNS"],
        ["PDT", "DT?", "JJ?", "NNS"],
        ["CD", "JJ?", "NN|NNS"],
        ["PRP"],
    ],
    "L": [["IN|TO", "DT", "JJS?", "JJ?", "NN|NNS"]],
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
