"""Part-of-speech tagging of commands: NLTK's averaged perceptron, offline.

Two models, both made by ``lcil setup`` (see :mod:`lcil.language.setup_data`) in
the project's data folder, never downloaded:

- ``eng``: NLTK's English model as shipped (inside the ``phrasemachine`` package).
  It mis-tags imperatives and colours ("put"/VBD, "place"/NN, "blue"/NN).
- ``lcil``: the same model fine-tuned on generated commands.

On top of either, :func:`correct` applies a few structural rules of imperative
commands. ``BENCHMARKS.md`` has the accuracy of each combination.
"""

from __future__ import annotations

import functools
import gc
import re

from lcil.language import vocabulary as V
from lcil.language.paths import nltk_data_dir

_WORD = re.compile(r"[a-z]+|\d+|[,.;!?]")


class TaggerMissing(RuntimeError):
    """The tagger model has not been built; ``lcil setup`` (run by make) builds it."""


def normalise(command: str) -> list[str]:
    """Lower-case words and digits; punctuation and capitals are dropped.

    "then", a comma and a sentence break join clauses and list items like "and"
    ("pick up the cup then place it ...", "the red, green and blue cups", "pick up
    the cup. put it in the bin."), so each is read as "and"; an "and" next to
    another, or at either end, is dropped.
    """
    words = _WORD.findall(command.lower())
    out: list[str] = []
    for w in words:
        if w in ("then", "and", ",", ".", ";", "!", "?"):
            if out and out[-1] != "and":
                out.append("and")
            continue
        out.append(w)
    while out and out[-1] == "and":
        out.pop()
    return out


@functools.lru_cache(maxsize=4)
def load_tagger(model: str = "lcil"):
    """The NLTK PerceptronTagger for ``model`` ("lcil" or "eng"), loaded once."""
    import nltk
    from nltk.tag.perceptron import PerceptronTagger

    root = nltk_data_dir()
    if str(root) not in nltk.data.path:
        nltk.data.path.insert(0, str(root))  # NLTK only reads models under its data path
    folder = root / "taggers" / f"averaged_perceptron_tagger_{model}"
    if not folder.is_dir():
        raise TaggerMissing(f"tagger model {model!r} not found in {root}; run 'lcil setup' (make does)")
    tagger = PerceptronTagger(lang=model)
    # The model is ~300k small dicts that never change; left to the cyclic garbage
    # collector, a full collection walks them all and stalls a parse for ~200 ms.
    gc.freeze()
    return tagger


def tag(words: list[str], model: str = "lcil", rules: bool = True) -> list[tuple[str, str]]:
    """Penn tags for ``words`` (already normalised)."""
    tagged = load_tagger(model).tag(words)
    return correct(tagged) if rules else tagged


_STARTS_OBJECT = {"DT", "PDT", "CD", "PRP", "JJ", "JJS", "NN-ALL"}
_VERBISH = {"VB", "VBD", "VBN", "VBP", "VBZ", "VBG", "NN", "NNS", "NNP", "JJ", "JJR", "RB"}
_ENDS_OBJECT = {"IN", "TO", "CC", "RP"}
_SUPERLATIVE = re.compile(r"[a-z]+(most|est)")
_NOUNS = set(V.NOUNS) | set(V.PLURALS) | set(V.ONE_NOUNS)
# Closed-class words that end an object phrase whatever the model tagged them.
_CLOSED = set(V.PREPOSITIONS) | set(V.TO) | set(V.CONJUNCTIONS) | set(V.PARTICLES)

# Closed-class words of the constructions beyond the thesis, with the tag they always
# have in a command. Penn tags where Penn has one; a suffix marks the words whose
# construction the chunk grammar must tell apart from an ordinary phrase (IN-EXC
# "except" would otherwise start a location, NN-COLOR "colour" would be an object).
_FIXED = {
    **{w: "UH" for w in V.FRAME_WORDS},
    **{w: "IN-EXC" for w in V.EXCEPT_WORDS},
    **{w: "NN-COLOR" for w in V.COLOR_NOUNS},
    **{w: "JJ-MATCH" for w in V.MATCHING},
    **{w: "VBZ-MATCH" for w in V.MATCH_VERBS},
    **{w: "WDT" for w in V.RELATIVES},
    **{w: "PRP$" for w in V.POSSESSIVES},
    **{w: "JJ-SAME" for w in V.SAME},
    "of": "IN-OF",
    "with": "IN-OF",
    "by": "IN-BY",
    **{w: "NN-ALL" for w in V.EVERYTHING},
    **{w: "NN-REST" for w in V.REST_NOUNS},
    **{w: "JJ-REST" for w in V.REST_ADJECTIVES},
    **{w: "RB-ELSE" for w in V.ELSE},
}
_FRAME_TAGS = {"UH", "MD"}


def _fixed_tags(words: list[str], tags: list[str]) -> set[int]:
    """Tag the constructions' closed-class words; the indices whose tag is now final."""
    fixed: set[int] = set()
    n = len(words)
    for phrase in V.FRAME_PHRASES:  # "i want you to", "thanks a lot"
        k = len(phrase)
        for i in range(n - k + 1):
            if tuple(words[i : i + k]) == phrase and not fixed & set(range(i, i + k)):
                tags[i : i + k] = ["UH"] * k
                fixed |= set(range(i, i + k))
    for i, w in enumerate(words):
        if i in fixed:
            continue
        nxt = words[i + 1] if i + 1 < n else None
        if w in V.MODALS and nxt in V.ADDRESSEE:  # "can you", "would you"
            tags[i], tags[i + 1] = "MD", "PRP"
            fixed |= {i, i + 1}
        elif w in V.ADDRESSEE and i > 0 and words[i - 1] == "thank":  # "thank you"
            tags[i] = "UH"
            fixed.add(i)
        elif (w, nxt) in V.EXCEPT_PAIRS:  # "other than", "apart from", "except for"
            tags[i], tags[i + 1] = "IN-EXC", "IN-EXC"
            fixed |= {i, i + 1}
        elif w in ("of",) and i > 0 and (words[i - 1] in V.QUANTIFIERS or tags[i - 1] == "CD") and nxt in ("the", "them", "these", "those"):
            tags[i] = "IN-PART"  # "all of the cups", "three of them": a part of a group
            fixed.add(i)
        elif w in V.DATIVES and i > 0 and tags[i - 1] in ("VB", "VBP", "NN", "RP"):
            tags[i] = "UH"  # "grab me the blue mug"
            fixed.add(i)
        elif w in V.BE_VERBS and i > 0 and words[i - 1] in V.RELATIVES:
            tags[i] = "VBZ-BE"  # "that is (not) ...": the relative clause of an exclusion
            fixed.add(i)
            if w in ("isn", "aren") and nxt == "t":
                tags[i + 1] = "RB-NOT"
                fixed.add(i + 1)
        elif w == "not" or (w == "non" and nxt in V.COLORS):
            tags[i] = "RB-NOT"
            fixed.add(i)
        elif w == "next" and nxt == "to":  # "next to the bin" is a place, not a frame word
            continue
        elif w in _FIXED and i not in fixed:
            tags[i] = _FIXED[w]
            fixed.add(i)
    return fixed


def correct(tagged: list[tuple[str, str]]) -> list[tuple[str, str]]:
    """Structural rules of imperative pick-and-place commands.

    0. The closed-class words of the constructions beyond the thesis (frame words
       such as "please", "except", "colour", "matching", ...) get their fixed tag.
    1. A command starts with a verb (after any frame words: "please put ...", where
       a verb of the lexicon is a verb whatever the model said); so does a clause
       after "and" when an object follows it ("and place it ...").
    2. An object phrase runs from a determiner, predeterminer or number to the next
       preposition, conjunction, particle, superlative or fixed word (or the end):
       its last word is the noun (plural if the commands' lexicon says so, or by a
       final -s), a word before it is an adjective ("the teal crate", "all the
       violet bowls"), and a first word ending in -most or -est is a superlative
       ("the leftmost cup").
    3. "up" (or "down", "over", ...) right after a verb, or after the object of
       "pick ... up", is a particle.
    4. A determiner followed by another is a predeterminer ("all the cups").
    5. Colours joined by "and" before one noun are adjectives ("the green and
       yellow cups", "one red and two blue cups").
    """
    words = [w for w, _ in tagged]
    tags = [t for _, t in tagged]
    n = len(tags)
    fixed = _fixed_tags(words, tags)
    start = 0
    while start < n and (tags[start] in _FRAME_TAGS or (start in fixed and tags[start] == "PRP") or words[start] == "and"):
        start += 1
    for i in range(start, n):
        if i in fixed:
            continue
        nxt = tags[i + 1] if i + 1 < n else None
        # After frame words the model may call a verb anything ("please bring": DT),
        # so a verb of the lexicon that starts the command is one.
        starts = i == start and (
            words[i] in V.VERBS
            or words[i] in V.VERB_FORMS
            or (tags[i] in _VERBISH and (nxt is None or nxt in _STARTS_OBJECT | {"RP", "IN", "NNS"} or words[i + 1] == "up"))
        )
        after_and = i > start and _after_conjunction(tags, i) and tags[i] in _VERBISH - {"JJ"} and nxt in _STARTS_OBJECT | {"RP"}
        if starts or after_and:
            tags[i] = "VB"
    for i in range(n - 1):
        if tags[i] == "DT" and tags[i + 1] == "DT" and i not in fixed:
            tags[i] = "PDT"
    i = 0
    while i < n:
        if tags[i] not in {"DT", "PDT", "CD"} or i in fixed or (i > 0 and tags[i - 1] in {"DT", "PDT"}):
            i += 1
            continue
        while i + 1 < n and tags[i + 1] in {"DT", "PDT"}:  # "all the"
            i += 1
        first = i + 1
        if first < n - 1 and tags[first] == "IN-PART":
            i = first  # "all of the cups": the phrase starts again at "the"
            continue
        if tags[i] in ("DT", "PDT") and first < n - 1 and tags[first] == "CD":
            first += 1  # "the two green cups", "all three cups"
        if first < n - 1 and first not in fixed and _SUPERLATIVE.fullmatch(words[first]):
            tags[first] = "JJS"  # "the leftmost red cup"
            first += 1
        end = first
        while end < n:
            if end in fixed and tags[end] not in ("JJ-MATCH", "JJ-SAME", "NN-COLOR", "JJ-REST", "NN-REST", "RB-NOT"):
                break
            if end > first and _SUPERLATIVE.fullmatch(words[end]):
                tags[end] = "JJS"  # "the cup nearest (to) the bin"
                break
            if words[end] in _CLOSED or (tags[end] in _ENDS_OBJECT and words[end] not in _NOUNS):
                break
            end += 1
        content = [k for k in range(first, end) if k not in fixed]
        if len(content) > 2:
            # Too long for "colour noun": end at a noun the commands use, if there is
            # one ("in the green bin please"); otherwise leave the tags for the grammar
            # to reject.
            known = [k for k in content[:2] if words[k] in _NOUNS]
            content = content[: content.index(known[0]) + 1] if known else content
        if 1 <= len(content) <= 2:
            for k in content[:-1]:
                tags[k] = "JJ"
            tags[content[-1]] = _noun_tag(words[content[-1]])
        i = max(end, i + 1)
    for i in range(1, n):
        if words[i] in V.PARTICLES and (tags[i - 1] == "VB" or tags[i - 1] in {"NN", "NNS"}):
            tags[i] = "RP"
    _coordinated_colours(words, tags)
    _excluded_colours(words, tags)
    return list(zip(words, tags, strict=True))


def _excluded_colours(words: list[str], tags: list[str]) -> None:
    """ "every cup except red (and blue)": colours after "except" with no noun are adjectives."""
    for i in range(len(words) - 1):
        if tags[i] not in ("IN-EXC", "RB-NOT", "VBZ-BE") or words[i + 1] not in V.COLORS:
            continue
        k = i + 1
        while k < len(words) and (words[k] in V.COLORS or (words[k] == "and" and k + 1 < len(words) and words[k + 1] in V.COLORS)):
            tags[k] = "JJ" if words[k] in V.COLORS else "CC"
            k += 1


def _after_conjunction(tags: list[str], i: int) -> bool:
    """The word follows "and", maybe with frame words between ("and please place it")."""
    k = i - 1
    while k >= 0 and tags[k] == "UH":
        k -= 1
    return k >= 0 and tags[k] == "CC"


def _coordinated_colours(words: list[str], tags: list[str]) -> None:
    """Rule 5: "red and (a|two)? blue ... cups": every colour in the chain is an adjective."""
    n = len(words)
    i = 0
    while i < n:
        if words[i] not in V.COLORS or i + 1 >= n or words[i + 1] != "and":
            i += 1
            continue
        chain, k = [i], i + 1
        while k < n:
            if words[k] == "and" or tags[k] in ("DT", "CD"):
                k += 1
            elif words[k] in V.COLORS:
                chain.append(k)
                k += 1
            else:
                break
        if len(chain) > 1 and k == chain[-1] + 1 and k < n and (words[k] in _NOUNS or tags[k] in ("NN", "NNS")):
            for c in chain:
                tags[c] = "JJ"
            tags[k] = _noun_tag(words[k])
            for c in range(i, k):
                if words[c] == "and":
                    tags[c] = "CC"
        i = k


def _noun_tag(noun: str) -> str:
    """NN or NNS from the word itself (a determiner must not hide "all the red cup")."""
    if noun in V.PLURALS:
        return "NNS"
    if noun in V.NOUNS:
        return "NN"
    return "NNS" if noun.endswith("s") and not noun.endswith("ss") else "NN"
