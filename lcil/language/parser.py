"""The high-level command parser (thesis 3.2.2): command + scene objects -> sub-tasks.

``parse("put two blue cups and one red cup in the green bin", scene)`` tags the
words, checks the grammar, reads what each phrase means and expands the command
into atomic "pick up the X cup" / "place it in the Z bin" steps, in the order the
command states them. Everything it rejects raises :class:`ParseError` with one
line saying which word broke which rule, or which object the scene lacks.

Pure: no simulator, no model weights beyond the tagger.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

from lcil.language import vocabulary as V
from lcil.language.grammar import Chunk, Clause, CommandSyntaxError, ParseError, clauses
from lcil.language.tagger import normalise, tag
from lcil.scene.commands import HOME_XY
from lcil.scene.objects import DEFAULT_SIZE, GRASPABLE_TYPES, OBJECT_TYPES, SIZES

# The type of a phrase that names no noun of its own ("everything", "the rest", "the
# blue ones", "them"): any graspable. In a scene whose graspables are all cups (the
# thesis's) it reads, and its messages say, "cup".
ANY = "object"

__all__ = ["CommandSyntaxError", "ParseError", "SceneObject", "SubTaskSpec", "UnknownWordError", "UnsatisfiableError", "load_scene", "parse"]


class UnsatisfiableError(ParseError):
    """The command is well formed but the scene does not hold what it asks for."""


class UnknownWordError(CommandSyntaxError):
    """A word no command uses (often a typo); the message suggests the nearest known word."""


class SceneFileError(ParseError):
    """A scene description that cannot be read."""


@dataclass(frozen=True)
class SceneObject:
    """An object as the parser sees it: type, colour and, when known, where it is.

    ``xy`` is the table position in the robot's frame (x away from the robot, y to
    its left), from a scene's ``position`` / ``x, y``, or derived from an image
    ``bbox`` (the camera looks down with image up = x, image right = -y).
    """

    type: str
    color: str | None
    xy: tuple[float, float] | None = None
    size: str | None = None  # a size class; None: the type's thesis size (lcil.scene.objects.DEFAULT_SIZE)

    @property
    def size_class(self) -> str:
        return self.size or DEFAULT_SIZE[self.type]


def spec_objects(scene) -> list[SceneObject]:
    """The parser's view of a sampled scene (``lcil.scene.objects.SceneSpec``): its ground truth."""
    return [SceneObject(o.type, o.color, (o.x, o.y), o.size) for o in scene.objects]


def load_scene(data: dict | str | Path) -> list[SceneObject]:
    """Scene objects from a scene description (dict, JSON text or a JSON file)."""
    if isinstance(data, Path) or (isinstance(data, str) and not data.lstrip().startswith("{")):
        try:
            data = json.loads(Path(data).read_text())
        except OSError as exc:
            raise SceneFileError(f"cannot read scene file {data}: {exc.strerror}") from exc
        except json.JSONDecodeError as exc:
            raise SceneFileError(f"scene file {data} is not JSON: {exc}") from exc
    elif isinstance(data, str):
        data = json.loads(data)
    if not isinstance(data, dict) or not isinstance(data.get("objects"), list):
        raise SceneFileError('a scene is {"objects": [{"type": "cup", "color": "red"}, ...]}')
    objects = []
    for k, o in enumerate(data["objects"]):
        if not isinstance(o, dict) or o.get("type") not in OBJECT_TYPES:
            raise SceneFileError(f"scene object {k}: 'type' must be one of {', '.join(OBJECT_TYPES)}; got {o!r}")
        color = o.get("color")
        if color is not None and color not in V.COLORS:
            raise SceneFileError(f"scene object {k}: unknown colour {color!r}; known: {', '.join(V.COLORS)}")
        size = o.get("size")
        if size is not None and size not in SIZES:
            raise SceneFileError(f"scene object {k}: unknown size {size!r}; known: {', '.join(SIZES)}")
        objects.append(SceneObject(o["type"], color, _position(o, k), size))
    return objects


def _position(o: dict, k: int) -> tuple[float, float] | None:
    try:
        if "position" in o:
            return float(o["position"][0]), float(o["position"][1])
        if "x" in o and "y" in o:
            return float(o["x"]), float(o["y"])
        if "bbox" in o:
            x1, y1, x2, y2 = (float(v) for v in o["bbox"])
            return -(y1 + y2) / 2, -(x1 + x2) / 2
    except (TypeError, ValueError, IndexError) as exc:
        raise SceneFileError(f"scene object {k}: unreadable position or bbox ({exc})") from exc
    return None


# -- what the phrases mean -----------------------------------------------------------------


@dataclass(frozen=True)
class Phrase:
    """An object phrase's meaning. ``count`` None = all; ``pronoun`` for "it".

    ``exclude``: phrases whose objects are left out ("every cup except the blue
    ones"); ``exact``: the count is also how many there must be ("both red cups").
    """

    type: str | None
    color: str | None = None
    count: int | None = 1
    superlative: str | None = None  # "leftmost", "rightmost", "nearest", "farthest"
    relation: tuple[str, Phrase] | None = None  # ("nearest" | "farthest", reference)
    pronoun: str | None = None
    text: str = ""
    exclude: tuple[Phrase, ...] = ()
    exact: bool = False
    other: bool = False  # "the other one": one more of the group the previous phrase named
    per_color: bool = False  # "a cup of each colour": the count for every colour on the table
    size: str | None = None  # "the large block": a size class

    @property
    def names_each_color(self) -> bool:
        """Its steps name the colour of each cup they pick (the words give no one colour)."""
        return bool(self.exclude)


def _phrases(chunk: Chunk, default_type: str = ANY) -> list[Phrase]:
    """An object chunk's meaning: one phrase, or one per coordinated colour.

    "the green and yellow cups" = all the green cups, then all the yellow ones; "one
    red and two blue cups" = one red cup, then two blue ones.
    """
    tokens = chunk.tokens
    exclude = tuple(p for x in chunk.exclusions if x.label == "X" for p in _excluded_phrases(x, default_type))
    qualified = [x for x in chunk.exclusions if x.label == "Q"]  # "the cup that is green"
    if qualified:
        color = qualified[-1].tokens[-1][0]
        if any(t == "JJ" for _, t in tokens) or tokens[-1][1] not in ("NN", "NNS"):
            raise CommandSyntaxError(f"'{chunk.text} {qualified[-1].text}': name the colour once ('the {color} cup')")
        tokens = [*tokens[:-1], (color, "JJ"), tokens[-1]]
    if any(t == "CC" for _, t in tokens):
        parts = _coordinated(tokens)
    else:
        parts = [tokens]
    out = []
    for part in parts:
        phrase = _phrase(Chunk("O", part), default_type)
        out.append(Phrase(**{**phrase.__dict__, "exclude": phrase.exclude + exclude, "text": chunk.text if len(parts) == 1 else phrase.text}))
    if exclude and any(p.superlative or p.relation or p.pronoun for p in out):
        raise CommandSyntaxError(f"'{chunk.text}': 'except' follows a group such as 'all the cups' or 'every cup'")
    return out


def _excluded_phrases(x: Chunk, default_type: str) -> list[Phrase]:
    """The phrases an exclusion leaves out: "except the green cup and the red one" -> two."""
    tokens = [tok for tok in x.tokens if tok[1] not in ("IN-EXC", "WDT", "VBZ-BE", "RB-NOT")]
    if any(t == "CC" for _, t in tokens) and tokens[-1][1] != "JJ":
        groups, current = [], []
        for tok in tokens:
            if tok[1] == "CC" and current and current[-1][1] in ("NN", "NNS"):
                groups.append(current)
                current = []
            else:
                current.append(tok)
        groups.append(current)
        if len(groups) > 1:
            return [p for g in groups for p in _phrases(Chunk("O", g), default_type)]
    return _phrases(_excluded(x), default_type)


def _excluded(x: Chunk) -> Chunk:
    """The object chunk inside an exclusion ("except the blue ones" -> "the blue ones")."""
    tokens = [tok for tok in x.tokens if tok[1] not in ("IN-EXC", "WDT", "VBZ-BE", "RB-NOT")]
    if tokens[-1][1] == "JJ":  # "excluding red": the red ones
        tokens.append(("ones", "NNS"))
    return Chunk("O", tokens)


def _coordinated(tokens) -> list:
    """Split "DET? c1 and DET? c2 ... NOUN" into one token list per colour, each with the noun."""
    noun = tokens[-1]
    segments, current = [], []
    for tok in tokens[:-1]:
        if tok[1] == "CC":
            segments.append(current)
            current = []
        else:
            current.append(tok)
    segments.append(current)
    prefix = [tok for tok in segments[0] if tok[1] in ("DT", "PDT")]
    if prefix and prefix[0][0] == "both":  # "both the red and the blue cup": one of each
        prefix = prefix[1:] or [("the", "DT")]
    out = []
    for seg in segments:
        if seg and seg[0][1] in ("DT", "PDT", "CD"):
            if seg[0][0] == "both":
                seg = seg[1:] if len(seg) > 1 and seg[1][1] == "DT" else [("the", "DT"), *seg[1:]]
            out.append([*seg, noun])
        else:
            out.append([*prefix, *seg, noun])
    return out


def _phrase(chunk: Chunk, default_type: str = ANY) -> Phrase:
    tokens = chunk.tokens
    if tokens[0][1] == "PRP":
        if tokens[0][0] not in V.PRONOUNS:
            raise CommandSyntaxError(f"'{tokens[0][0]}' is not a pronoun a command can use; say 'it'")
        return Phrase(None, pronoun=tokens[0][0], text=chunk.text)
    tags = [t for _, t in tokens]
    if len(tokens) == 5 and tags[2] == "IN-OF" and tags[4] == "NN-COLOR":  # "a cup of each colour"
        one = _phrase(Chunk("O", tokens[:2]), default_type)
        return Phrase(**{**one.__dict__, "text": chunk.text, "per_color": True})
    if len(tokens) > 2 and tags[1] == "IN-PART":
        return _part_of(chunk, tokens, default_type)
    if tags == ["PRP", "PDT"]:  # "them all"
        return Phrase(None, pronoun=tokens[0][0], text=chunk.text)
    if tags[0] == "NN-ALL" or (len(tokens) == 1 and tokens[0][0] in V.PREDETERMINERS) or "NN-REST" in tags:
        return Phrase(ANY, None, None, text=chunk.text)  # "everything (else)", "all (but ...)", "the rest"
    if "RB-NOT" in tags:  # "the non-red cups": all the cups but the red ones
        k = tags.index("RB-NOT")
        kept = [tok for tok in tokens[:k] if tok[1] in ("DT", "PDT")] or [("", "DT")]  # "non-red cups": a bare plural
        base = _phrase(Chunk("O", [*kept, tokens[-1]]), default_type)
        left_out = Phrase(base.type, _color(tokens[k + 1][0]), None, size=base.size)
        return Phrase(**{**base.__dict__, "exclude": (left_out,), "text": chunk.text})
    if "JJ-REST" in tags:
        rest = [tok for tok in tokens if tok[1] != "JJ-REST"]
        if rest[-1][1] == "NN":  # "the other one", "the other cup": one, of the group named before
            return Phrase(**{**_phrase(Chunk("O", rest), default_type).__dict__, "text": chunk.text, "other": True})
        # "the other cups", "the remaining red mugs": all that are left
        return Phrase(**{**_phrase(Chunk("O", [("all", "PDT"), *rest[1:]]), default_type).__dict__, "text": chunk.text})
    relation = None
    for k in range(1, len(tokens)):
        if tokens[k][1] == "JJS" and k > 1 and tokens[k - 1][1] in ("NN", "NNS"):
            relation = (_superlative(tokens[k][0], relation=True), _phrase(Chunk("O", _strip_preposition(tokens[k + 1 :])), "bin"))
            tokens = tokens[:k]
            break
    if tokens[0][1] in ("JJ", "NNS"):  # a bare plural: "red cups" = all the red cups
        tokens = [("", "DT"), *tokens]
    exact = False
    if len(tokens) > 2 and tokens[0][1] in ("DT", "PDT") and tokens[1][1] == "CD" or (len(tokens) > 3 and tokens[1][1] == "DT" and tokens[2][1] == "CD"):
        # "the two blue cups", "all three cups": exactly that many; "any two cups": two
        exact = tokens[0][0] != "any"
        tokens = tokens[[t for _, t in tokens].index("CD") :]
    det, det_tag = tokens[0]
    words = tokens[1:]
    if det_tag == "PDT" and words and words[0][1] == "DT":
        words = words[1:]
    superlative = None
    if words and words[0][1] == "JJS":
        superlative = _superlative(words[0][0])
        words = words[1:]
    noun, noun_tag = words[-1]
    color = _color(words[0][0]) if len(words) == 2 else None
    obj_type = _noun_type(noun, default_type)
    size = getattr(noun, "size", None)
    if det == "both":
        count, exact = 2, True
    elif det == "all" or det == "":
        count = None
    elif det_tag == "CD":
        count = V.NUMBERS.get(det) or V.DIGITS.get(det)
        if not count:
            raise CommandSyntaxError(f"'{det}' is not a number lcil reads; use one to ten")
    elif det in V.UNIVERSAL_DETERMINERS or (det in ("the", "these", "those") and noun_tag == "NNS"):
        count = None
    else:
        count = 1
    if superlative and count != 1:
        singular = V.PLURALS.get(noun, noun)
        raise CommandSyntaxError(f"'{superlative}' picks one object: say 'the {superlative} {singular}'")
    return Phrase(obj_type, color, count, superlative, relation, text=chunk.text, exact=exact, size=size)


def _part_of(chunk: Chunk, tokens, default_type: str) -> Phrase:
    """ "all of the cups", "three of the red mugs", "both of them": a quantifier over a group."""
    quantifier, group = tokens[0], tokens[2:]
    if group[0][1] == "PRP":
        whole = Phrase(default_type, None, None, text=chunk.text)  # "them": the cups on the table
    else:
        whole = _phrase(Chunk("O", group), default_type)
    word = quantifier[0]
    if word == "both":
        count, exact = 2, True
    elif quantifier[1] == "CD":
        count, exact = V.NUMBERS.get(word) or V.DIGITS.get(word), False
        if not count:
            raise CommandSyntaxError(f"'{word}' is not a number lcil reads; use one to ten")
    elif word in ("a", "an", "any", "one"):
        count, exact = 1, False
    else:  # all, each, every
        count, exact = None, False
    return Phrase(whole.type, whole.color, count, text=chunk.text, exact=exact, size=whole.size)


def _strip_preposition(tokens):
    return tokens[1:] if tokens and tokens[0][1] in ("IN", "TO") else tokens


def _superlative(word: str, relation: bool = False) -> str:
    meaning = V.SUPERLATIVES.get(word)
    if meaning is None or (relation and meaning not in ("nearest", "farthest")):
        allowed = "nearest, closest, farthest" if relation else ", ".join(V.SUPERLATIVES)
        raise CommandSyntaxError(f"'{word}' is not a position lcil understands; use {allowed}")
    return meaning


def _color(word: str) -> str:
    if word not in V.COLORS:
        raise CommandSyntaxError(f"'{word}' is not a colour lcil knows; known colours: {', '.join(V.COLORS)}")
    return word


def _noun_type(noun: str, default_type: str = ANY) -> str:
    """The object type a noun names; "one"/"ones" stand for the phrase's own kind."""
    if noun in V.ONE_NOUNS:
        return default_type
    singular = V.PLURALS.get(noun, noun)
    if singular not in V.NOUNS:
        names = ", ".join(V.NOUNS)
        raise CommandSyntaxError(f"'{noun}' is not an object lcil knows; objects are: {names}")
    return V.NOUNS[singular][1]


def _location(chunk: Chunk) -> Phrase:
    phrase = _phrase(Chunk("O", chunk.tokens[1:]), "bin")
    if phrase.type != "bin":
        raise CommandSyntaxError(f"'{chunk.text}': a location must be a bin, box, basket or container")
    if phrase.count not in (1,):
        raise CommandSyntaxError(f"'{chunk.text}': name one bin, such as 'in the blue bin'")
    return phrase


# -- sub-tasks --------------------------------------------------------------------------------


@dataclass(frozen=True)
class SubTaskSpec:
    """One atomic step, as ``lcil parse`` prints it."""

    action: str  # "pick" | "place"
    type: str
    color: str | None
    target: int | None  # scene object it acts on; None when the scene cannot tell
    matches: tuple[int, ...]  # every object the instruction's words fit
    size: str | None = None  # the size class the words name, if any

    @property
    def text(self) -> str:
        adjective = "".join(f"{w} " for w in (self.size, self.color) if w)
        if self.action == "pick":
            return f"pick up the {adjective}{self.type}"
        return f"place it in the {adjective}{self.type}"

    def to_json(self) -> dict:
        return {
            "action": self.action,
            # "size" where the words name one ("the large block"): the design's keys otherwise.
            "object": {"type": self.type, "color": self.color, **({"size": self.size} if self.size else {})},
            "text": self.text,
            "target": self.target,
            "matches": list(self.matches),
        }


def parse(command: str, scene: list[SceneObject] | dict, model: str = "lcil") -> list[SubTaskSpec]:
    """Sub-tasks that carry out ``command`` in ``scene``."""
    if not isinstance(command, str):
        raise ParseError(f"a command is text; got {type(command).__name__}")
    objects = load_scene(scene) if isinstance(scene, dict) else list(scene)
    return _expand(clauses(_tagged(command, model)), objects)


def _tagged(command: str, model: str):
    """The command's words, tagged and checked, its size words bound to their nouns."""
    words = normalise(command)
    if not words:
        raise CommandSyntaxError("empty command: expected a verb such as 'put' or 'pick up'")
    kept, sizes = [], []
    for word in words:  # tagged without them: the tagger never saw two adjectives before a noun
        if word in V.SIZE_WORDS:
            sizes.append((len(kept), word))
        else:
            kept.append(word)
    tagged = tag(kept, model)
    check_words(tagged)
    return _bind_sizes(tagged, sizes)


class _Sized(str):
    """A noun that carries the size adjective bound to it ("large" in "the large red block"):
    the size class, the word as typed ("big") and how many words stood between it and
    the noun (1: "red"), so a phrase quoted back reads as it was typed."""

    size: str
    spoken: str
    lead: int


# What may stand between a size word and its noun: colour words, "and" / "or" between
# them ("the large red and blue blocks"), "non" ("the large non-red blocks").
_BETWEEN_SIZE_AND_NOUN = ("JJ", "CC", "RB-NOT")


def _bind_sizes(tagged, sizes):
    """Each size word (``sizes``: where it stood among the tagged words, and the word)
    travels with the noun it qualifies, so the grammar's object phrases (one colour
    adjective) hold for "the small blue cup" too."""
    tagged = list(tagged)
    bound: dict[int, str] = {}
    said: dict[int, tuple[str, int]] = {}
    for at, word in sizes:
        noun = next((k for k in range(at, len(tagged)) if tagged[k][1].startswith("NN")), None)
        if noun is None or any(t not in _BETWEEN_SIZE_AND_NOUN for _, t in tagged[at:noun]):
            raise CommandSyntaxError(f"'{word}' must stand before the noun it describes, as in 'the {word} red cup'")
        size = V.SIZE_WORDS[word]
        if bound.get(noun, size) != size:
            raise CommandSyntaxError(f"'{word}': one object phrase names one size")
        bound[noun] = size
        said.setdefault(noun, (word, noun - at))
    for k, size in bound.items():
        sized = _Sized(tagged[k][0])
        sized.size = size
        sized.spoken, sized.lead = said[k]
        tagged[k] = (sized, tagged[k][1])
    return tagged


def can_grow(command: str, model: str = "lcil") -> bool:
    """Whether the command names its cups by a property rather than a number ("all the red
    cups", "the rest", "sort the cups by colour"): a cup with that property that appears
    later is the command's too. A command that does not parse cannot grow."""
    try:
        parts = clauses(_tagged(command, model))
        for part in parts:
            if part.by_color or (part.location is not None and part.location.label == "M"):
                return True
            if part.verb is not None and part.verb.words[0] in V.SORT_VERBS:
                return True
            for chunk in part.objects:
                if any(p.count is None and not p.pronoun for p in _phrases(chunk)):
                    return True
    except ParseError:
        return False
    return False


def _expand(parts: list[Clause], scene: list[SceneObject]) -> list[SubTaskSpec]:
    """The clauses' sub-tasks in the order the command states them.

    A clause with a location picks and places each cup it names; "it" places the
    cup the previous clause picked; a clause without a location picks one cup (it
    must be the last, or be followed by "... and place it ..."); "by colour", "the
    matching bin" or the verb "sort" send each cup to the bin of its own colour.
    """
    resolver = _Resolver(scene)
    out: list[SubTaskSpec] = []
    held: Clause | None = None  # the clause whose pick left a cup in the gripper
    verb: Chunk | None = None
    where: Chunk | None = None  # the last clause's location
    previous: Phrase | None = None  # the last object phrase, for "the other one"
    for part in parts:
        if part.verb is not None and part.verb.words[0] in V.VERB_FORMS:  # "would you mind putting ..."
            part = Clause(Chunk("V", [(V.VERB_FORMS[part.verb.words[0]], "VB"), *part.verb.tokens[1:]]), part.objects, part.location, part.by_color)
        verb = part.verb or verb
        if verb.words[0] == "leave" and part.location is None:  # "... and leave the rest": nothing to do
            for phrase in (p for o in part.objects for p in _phrases(o)):
                _check_pickable(phrase)
            continue
        if part.verb is None and part.location is None and where is not None:
            part = Clause(None, part.objects, where, part.by_color)  # "... into the bin, then the red cup"
        where = part.location or where
        phrases = [q for o in part.objects for p in _phrases(o) for q in resolver.each_color(_after(p, previous))]
        previous = phrases[-1]
        first = phrases[0]
        if first.pronoun and len(phrases) > 1:
            raise CommandSyntaxError(f"'{first.text}' must be the only object of '{verb.text}'")
        by_color = part.by_color or (part.location is not None and part.location.label == "M") or verb.words[0] in V.SORT_VERBS
        if held is not None and not (first.pronoun and part.location is not None and not by_color):
            raise UnsatisfiableError(
                f"'{held.verb.text} {held.objects[0].text}' leaves the cup in the gripper, so the next part "
                f"must place it ('... and place it in the blue bin'), not '{part.objects[0].text}'"
            )
        if by_color:
            out += _sort_by_color(part, phrases, resolver)
            continue
        if part.location is None:
            last = part.objects[-1].words[-1]
            if first.pronoun or verb.words[0] not in V.PICK_VERBS:
                raise CommandSyntaxError(f"expected a location such as 'in the blue bin' after '{last}'")
            _check_pickable(first)
            cups = [c for phrase in phrases for c in resolver.cups(phrase)]
            if len(cups) > 1:
                raise UnsatisfiableError(
                    f"'{' and '.join(o.text for o in part.objects)}' is {len(cups)} cups and the gripper holds one at a "
                    f"time; say where to put them, e.g. 'put {part.objects[0].text} in the blue bin'"
                )
            out.append(resolver.pick(first, cups[0]))
            held = part
            continue
        bin_phrase = _location(part.location)
        bin_index = resolver.one_bin(bin_phrase)
        if first.pronoun:
            if out and held is None:
                raise UnsatisfiableError(f"'{first.text}' in '{verb.text} {first.text} {part.location.text}': the gripper holds nothing then")
            out.append(resolver.place(bin_phrase, bin_index))
            held = None
            continue
        for phrase in phrases:
            _check_pickable(phrase)
            for cup in resolver.cups(phrase):
                out += [resolver.pick(phrase, cup), resolver.place(bin_phrase, bin_index)]
    if not out:
        raise UnsatisfiableError("the command leaves every cup where it is: there is nothing to do")
    return out


def _after(phrase: Phrase, previous: Phrase | None) -> Phrase:
    """ "the other one" takes the colour of the group named before it ("one of the blue cups")."""
    if not phrase.other or phrase.color is not None or previous is None:
        return phrase
    return Phrase(**{**phrase.__dict__, "color": previous.color, "type": previous.type or phrase.type,
                     "size": phrase.size or previous.size})


def _sort_by_color(part: Clause, phrases: list[Phrase], resolver: _Resolver) -> list[SubTaskSpec]:
    """Each cup the clause names goes to the bin of its colour; cups without one stay."""
    if part.location is not None and part.location.label == "L":
        bins = _phrase(Chunk("O", part.location.tokens[1:]), "bin")
        if bins.type != "bin" or bins.color is not None or bins.count == 1:
            raise CommandSyntaxError(f"'{part.location.text}': sorting by colour sends each cup to its own bin; say 'into the bins'")
    if phrases[0].pronoun:
        if phrases[0].pronoun != "them":
            raise CommandSyntaxError(f"'{phrases[0].text}': sort 'them' or name the cups ('sort the cups by colour')")
        phrases = [Phrase(ANY, None, None, text=phrases[0].text)]
    cups: list[int] = []
    for phrase in phrases:
        _check_pickable(phrase)
        cups += [c for c in resolver.cups(phrase, remove=False) if c not in cups]
    bins = {resolver.scene[i].color: i for i in range(len(resolver.scene)) if resolver.scene[i].type == "bin"}
    targets = [c for c in cups if resolver.scene[c].color in bins]
    if not targets:
        described = " and ".join(o.text for o in part.objects)
        noun = resolver._noun(Phrase(phrases[0].type), 1) if len({p.type for p in phrases}) == 1 else resolver.any_noun
        raise UnsatisfiableError(f"'{described}': no {noun} has a bin of its colour ({', '.join(str(c) for c in sorted(bins, key=str))} bins)")
    out = []
    for cup in resolver.nearest_home_first(targets):
        bin_index = bins[resolver.scene[cup].color]
        out += [resolver.pick_colored(cup), resolver.place(Phrase("bin", resolver.scene[bin_index].color), bin_index)]
    return out


def check_words(tagged) -> None:
    """Refuse a word no command uses, naming it and, where one is close, the word meant."""
    known = V.known_words()
    for word, tag_ in tagged:
        if word in known or word.isdigit():
            continue
        guess = V.closest_word(word, tag_)
        hint = f": did you mean '{guess}'?" if guess else V.word_hint(tag_)
        raise UnknownWordError(f"unknown word '{word}'{hint}")


def _check_pickable(phrase: Phrase) -> None:
    if phrase.type != ANY and phrase.type not in GRASPABLE_TYPES:
        raise UnsatisfiableError(f"'{phrase.text}': bins stay on the table; only cups can be picked up")


class _Resolver:
    """Finds the scene objects phrases refer to; cups picked once are gone."""

    def __init__(self, scene: list[SceneObject]):
        self.scene = scene
        self.on_table = {i for i, o in enumerate(scene) if o.type in GRASPABLE_TYPES}
        # What a phrase without a noun of its own is called: "cup" where every graspable is one.
        self.any_noun = "cup" if all(o.type == "cup" for o in scene if o.type in GRASPABLE_TYPES) else ANY

    def _matching(self, phrase: Phrase, pool) -> list[int]:
        def fits(i: int, p: Phrase) -> bool:
            o = self.scene[i]
            kind = o.type in GRASPABLE_TYPES if p.type == ANY else o.type == p.type
            return kind and (p.color is None or o.color == p.color) and (p.size is None or o.size_class == p.size)

        return [i for i in pool if fits(i, phrase) and not any(fits(i, ex) for ex in phrase.exclude)]

    def nearest_home_first(self, indices: list[int]) -> list[int]:
        def key(i):
            xy = self.scene[i].xy
            return (math.hypot(xy[0] - HOME_XY[0], xy[1] - HOME_XY[1]) if xy else 0.0, i)

        return sorted(indices, key=key)

    def each_color(self, phrase: Phrase) -> list[Phrase]:
        """ "a cup of each colour": one phrase per colour on the table, nearest colour first."""
        if not phrase.per_color:
            return [phrase]
        order = self.nearest_home_first(self._matching(Phrase(phrase.type), self.on_table))
        colors = list(dict.fromkeys(self.scene[i].color for i in order))
        if not colors:
            raise UnsatisfiableError(f"'{phrase.text}': the scene has no {self._noun(Phrase(phrase.type))} left")
        return [Phrase(phrase.type, c, phrase.count, text=phrase.text, size=phrase.size) for c in colors]

    def cups(self, phrase: Phrase, remove: bool = True) -> list[int]:
        """The cups a phrase asks for, in the order they will be picked."""
        candidates = self.nearest_home_first(self._matching(phrase, self.on_table))
        described = phrase.text
        if phrase.superlative or phrase.relation:
            candidates = [self._select(phrase, candidates)]
        elif phrase.count is None:
            if not candidates:
                raise UnsatisfiableError(f"'{described}': the scene has no {self._noun(phrase)} left to pick")
        elif len(candidates) < phrase.count:
            raise UnsatisfiableError(
                f"'{described}' asks for {phrase.count} but the scene has {len(candidates)} {self._noun(phrase, len(candidates))}"
                + (" left" if len(self._matching(phrase, range(len(self.scene)))) > len(candidates) else "")
            )
        elif phrase.exact and len(candidates) != phrase.count:
            raise UnsatisfiableError(
                f"'{described}' means exactly {phrase.count} but the scene has {len(candidates)} {self._noun(phrase, len(candidates))}; "
                f"say how many ('two ...') or 'all ...'"
            )
        else:
            candidates = candidates[: phrase.count]
        return candidates

    def _select(self, phrase: Phrase, candidates: list[int]) -> int:
        if not candidates:
            raise UnsatisfiableError(f"'{phrase.text}': the scene has no {self._noun(phrase)}")
        if phrase.superlative in ("largest", "smallest") and not phrase.relation:
            return self._by_size(phrase, candidates)
        if any(self.scene[i].xy is None for i in candidates):
            raise SceneFileError(f"'{phrase.text}' needs object positions; the scene gives none for some objects")
        if phrase.relation:
            kind, ref_phrase = phrase.relation
            ref = self._unique(ref_phrase, range(len(self.scene)))
            rx, ry = self.scene[ref].xy or (0.0, 0.0)
            if self.scene[ref].xy is None:
                raise SceneFileError(f"'{phrase.text}' needs the position of the {self._noun(ref_phrase, 1)}")
            dist = {i: math.hypot(self.scene[i].xy[0] - rx, self.scene[i].xy[1] - ry) for i in candidates}
            return min(candidates, key=lambda i: (dist[i] if kind == "nearest" else -dist[i], i))
        if phrase.superlative in ("largest", "smallest"):
            return self._by_size(phrase, candidates)
        score = {
            "leftmost": lambda i: -self.scene[i].xy[1],
            "rightmost": lambda i: self.scene[i].xy[1],
            "nearest": lambda i: math.hypot(self.scene[i].xy[0] - HOME_XY[0], self.scene[i].xy[1] - HOME_XY[1]),
            "farthest": lambda i: -math.hypot(self.scene[i].xy[0] - HOME_XY[0], self.scene[i].xy[1] - HOME_XY[1]),
        }[phrase.superlative]
        return min(candidates, key=lambda i: (score(i), i))

    def _unique(self, phrase: Phrase, pool) -> int:
        found = self._matching(phrase, pool)
        if len(found) == 1:
            return found[0]
        if not found:
            raise UnsatisfiableError(f"'{phrase.text}': the scene has no {self._noun(phrase, 1)}")
        colors = ", ".join(sorted({str(self.scene[i].color) for i in found}))
        if len({self.scene[i].color for i in found}) == 1 and len({self.scene[i].size_class for i in found}) > 1:
            raise UnsatisfiableError(
                f"'{phrase.text}' could be any of {len(found)} {self._noun(phrase)} ({colors}); name its size"
            )
        raise UnsatisfiableError(
            f"'{phrase.text}' could be any of {len(found)} {self._noun(phrase)} ({colors}); name its colour"
        )

    def _by_size(self, phrase: Phrase, candidates: list[int]) -> int:
        """ "the largest bin": the one object of the largest size class among those the
        words fit (the smallest, for "smallest"); two of that size need another word."""
        rank = {size: k for k, size in enumerate(SIZES)}
        pick = max if phrase.superlative == "largest" else min
        extreme = pick(rank[self.scene[i].size_class] for i in candidates)
        best = [i for i in candidates if rank[self.scene[i].size_class] == extreme]
        if len(best) > 1:
            colors = ", ".join(sorted({str(self.scene[i].color) for i in best}))
            raise UnsatisfiableError(
                f"'{phrase.text}' could be any of {len(best)} {SIZES[extreme]} {self._noun(phrase)} ({colors}); name its colour")
        return best[0]

    def one_bin(self, phrase: Phrase) -> int:
        if phrase.superlative:  # "the largest bin", "the leftmost bin"
            return self._select(phrase, self._matching(phrase, range(len(self.scene))))
        return self._unique(phrase, range(len(self.scene)))

    def pick(self, phrase: Phrase, cup: int) -> SubTaskSpec:
        """Pick ``cup``: every cup still on the table that the step's words fit matches."""
        if phrase.names_each_color:
            return self.pick_colored(cup)
        # A step's words name the object's type: a phrase without a noun ("the blue
        # ones", "everything") takes the picked object's; a size superlative ("the
        # largest red block") names the size it chose where the rest would fit others.
        obj_type = self.scene[cup].type if phrase.type == ANY else phrase.type
        size = phrase.size
        if phrase.superlative in ("largest", "smallest"):
            size = self._size_if_needed(obj_type, phrase.color, cup)
        pool = self._matching(Phrase(obj_type, phrase.color, size=size), self.on_table)
        self.on_table.discard(cup)
        return SubTaskSpec("pick", obj_type, phrase.color, cup, tuple(sorted(pool)), size)

    def pick_colored(self, cup: int) -> SubTaskSpec:
        """Pick ``cup`` with words that name its colour ("pick up the red cup"), and its
        size where a same-coloured one of the other size is on the table."""
        o = self.scene[cup]
        return self.pick(Phrase(o.type, o.color, size=self._size_if_needed(o.type, o.color, cup)), cup)

    def _size_if_needed(self, obj_type: str, color: str | None, cup: int) -> str | None:
        """``cup``'s size class where the words' type (and colour) on the table come in both sizes."""
        sizes = {self.scene[i].size_class for i in self._matching(Phrase(obj_type, color), self.on_table)}
        return self.scene[cup].size_class if len(sizes) > 1 else None

    def place(self, phrase: Phrase, bin_index: int) -> SubTaskSpec:
        if phrase.superlative:  # "the largest bin": the step names the bin it chose by its colour
            return SubTaskSpec("place", "bin", self.scene[bin_index].color, bin_index, (bin_index,))
        return SubTaskSpec("place", "bin", phrase.color, bin_index, (bin_index,), phrase.size)

    def _noun(self, phrase: Phrase, count: int = 2) -> str:
        adjective = "".join(f"{w} " for w in (phrase.size, phrase.color) if w)
        noun = self.any_noun if phrase.type == ANY else phrase.type
        return f"{adjective}{noun}{'s' if count != 1 else ''}"
