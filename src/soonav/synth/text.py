"""Writing a structured description as the five FAO parts, with varied templates and synonyms.

Parts: attributes, relations, region, nearby region, and a full description of at most
three sentences combining them. Category and attribute words are written exactly as the
object files name them (``coffee#table`` -> "coffee table"), so language stays grounded in
what the object features show. Verbs and pronouns agree in number with plural raw names
("clothes"), and room types whose name is also an object category ("toilet") or a plural
("stairs") are written with a room noun ("powder room", "stairwell"), chosen once per render
so that the five parts call the room the same and never "the toilet in the toilet".
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from soonav.synth.catalog import ORDINALS
from soonav.synth.resolve import Description, Mention, Relation

NUMBERS = {2: "two", 3: "three", 4: "four"}
#: Raw names (as words) that are grammatically plural; any other name ending in a lone "s" counts too.
PLURAL_NAMES = frozenset(
    {"clothes", "towels", "books", "stairs", "curtains", "shoes", "pillows", "blinds", "glasses", "dishes", "plants"}
)
_SINGULAR_S_ENDINGS = ("ss", "us", "is", "as", "os")
#: How a count of a plural name is said ("two piles of clothes").
COUNT_NOUNS = {"clothes": "piles of clothes"}
#: Room nouns for room types that must not be written as their raw type.
REGION_NAMES = {
    "toilet": ("toilet room", "powder room", "half bathroom"),
    "stairs": ("stairwell", "staircase"),
}
#: Relation phrases; ``{o}`` is the other object with its determiner ("the sofa", "another sofa").
REL_PHRASES = {
    "on": ("on {o}", "on top of {o}", "placed on {o}", "on {o}"),
    "under": ("under {o}", "supporting {o}", "holding {o}", "below {o}"),
    "above": ("above {o}", "over {o}", "hanging above {o}"),
    "below": ("below {o}", "under {o}", "beneath {o}"),
    "in front of": ("in front of {o}", "in front of {o}", "just in front of {o}"),
    "next to": ("next to {o}", "beside {o}", "close to {o}", "by {o}"),
    "left of": ("left of {o}", "to the left of {o}", "left of {o}"),
    "right of": ("right of {o}", "to the right of {o}", "right of {o}"),
}
INTROS = ("I want to find", "Please find", "Find", "Go to", "Look for", "Navigate to", "Search for", "I am looking for")
NEAR = ("next to", "near", "close to", "beside", "connected to", "adjacent to", "right by")
#: "{be}" becomes "is" or "are"; the pair holds a verb's singular and plural forms.
BE_IN = ("{be} in", "{be} located in", "can be found in", "{be} placed in", "{be} set in", ("stands in", "stand in"))


def _pick(rng: np.random.Generator, options) -> str:
    return options[int(rng.integers(len(options)))]


def _word(category: str) -> str:
    return category.replace("#", " ")


def is_plural(category: str) -> bool:
    """Whether a raw name is a plural noun ("clothes", "towels"), so it takes "are" and "they"."""
    word = _word(category).split()[-1]
    return word in PLURAL_NAMES or (word.endswith("s") and not word.endswith(_SINGULAR_S_ENDINGS))


def region_names(kind: str) -> tuple[str, ...]:
    """The nouns a room type may be written as."""
    return REGION_NAMES.get(kind, (kind,))


def _plural(category: str) -> str:
    """The plural noun for a count of ``category`` ("two lights", "two boxes", "two piles of clothes")."""
    word = _word(category)
    if is_plural(category):
        return COUNT_NOUNS.get(word, f"sets of {word}")
    if word.endswith("shelf"):
        return word[:-1] + "ves"
    if word.endswith(("s", "sh", "ch", "x", "z")):
        return word + "es"
    if word.endswith("y") and word[-2:-1] not in "aeiou":
        return word[:-1] + "ies"
    return word + "s"


def _article(phrase: str) -> str:
    return ("an " if phrase[0] in "aeiou" else "a ") + phrase


def _join(words: list[str]) -> str:
    if len(words) <= 1:
        return "".join(words)
    return ", ".join(words[:-1]) + " and " + words[-1]


def _cap(text: str) -> str:
    return text[:1].upper() + text[1:]


@dataclass(frozen=True)
class _Wording:
    """Word choices fixed for one render: the target's noun and number, and the room nouns."""

    cat: str
    plural: bool
    region: str
    nearby: tuple[str, ...]

    @property
    def be(self) -> str:
        return "are" if self.plural else "is"

    @property
    def it(self) -> str:
        return "They" if self.plural else "It"

    @property
    def it_is(self) -> str:
        return f"{self.it} {self.be}"

    def verb(self, forms) -> str:
        """A verb phrase in the target's number: a "{be}" template or a (singular, plural) pair."""
        if isinstance(forms, tuple):
            return forms[1] if self.plural else forms[0]
        return forms.format(be=self.be)


def _room_noun(kind: str, avoid: tuple[str, ...], rng: np.random.Generator) -> str:
    """A noun for room type ``kind`` containing none of the object names ``avoid`` (when there is one)."""
    options = region_names(kind)
    clean = [o for o in options if not any(re.search(rf"\b{re.escape(a)}\b", o) for a in avoid)]
    return _pick(rng, clean or options)


def _wording(desc: Description, rng: np.random.Generator) -> _Wording:
    cat = _word(desc.target.category)
    mentioned = (cat, *(_word(r.other.category) for r in desc.relations), *(_word(t.category) for t in desc.traits))
    region = _room_noun(desc.region, mentioned, rng)
    nearby = []
    for kind in desc.nearby:
        if kind == desc.region:  # the room's only neighbours are of its own type
            nearby.append(f"another {region}")
            continue
        noun = _room_noun(kind, mentioned, rng)
        nearby.append(f"the {noun}" if kind == "stairs" else _article(noun))
    return _Wording(cat, is_plural(desc.target.category), region, tuple(nearby))


def _mention(m: Mention) -> str:
    adjs = [v for _, v in m.attributes]
    return " ".join([*adjs, _word(m.category)])


def _object_np(desc: Description, w: _Wording, rng: np.random.Generator) -> str:
    """'a large, round vase' ('large round clothes' for a plural name)."""
    adjs = [v for _, v in desc.target.attributes]
    sep = ", " if rng.random() < 0.5 else " "
    phrase = sep.join(adjs) + " " + w.cat if adjs else w.cat
    return phrase if w.plural else _article(phrase)


def _relations(desc: Description, rng: np.random.Generator) -> str:
    """'next to the sofa and left of another sofa' (a repeated mention becomes 'another ...')."""
    seen: set[str] = set()
    used: set[str] = set()
    out = []
    for rel in desc.relations:
        name = _mention(rel.other)
        det = "the"
        if name in seen:
            det = "other" if is_plural(rel.other.category) else "another"
        seen.add(name)
        out.append(_relation(rel, f"{det} {name}", used, rng))
    return _join(out)


def _relation(rel: Relation, other: str, used: set[str], rng: np.random.Generator) -> str:
    """One relation phrase, avoiding a phrase already used in the same list ("holding ... and holding ...")."""
    options = REL_PHRASES[rel.kind]
    phrase = _pick(rng, [p for p in options if p not in used] or options)
    used.add(phrase)
    return phrase.format(o=other)


def _trait(m: Mention, rng: np.random.Generator) -> str:
    if m.count is not None:
        return _pick(rng, ("with {n} {p}", "that has {n} {p}", "containing {n} {p}")).format(
            n=NUMBERS[m.count], p=_plural(m.category)
        )
    thing = _mention(m)
    if is_plural(m.category):
        return _pick(rng, ("with {a}", "with {a}", "that has {a}", "where there are {a}")).format(a=thing)
    return _pick(rng, ("with {a}", "with {a}", "that has {a}", "where there is {a}")).format(a=_article(thing))


def _floor(desc: Description) -> str:
    return f"the {ORDINALS[desc.floor]} floor" if desc.floor is not None else ""


def _region(desc: Description, w: _Wording, rng: np.random.Generator, short_floor: float = 0.5) -> str:
    """'the bedroom on the second floor with a blue rug' (no verb); 'the second-floor bedroom' sometimes."""
    out = f"the {w.region}"
    if desc.floor is not None:
        short = rng.random() < short_floor
        out = f"the {ORDINALS[desc.floor]}-floor {w.region}" if short else f"{out} on {_floor(desc)}"
    traits = [_trait(t, rng) for t in desc.traits]
    if traits:
        out += " " + " and ".join(traits)
    return out


def attributes_part(desc: Description, w: _Wording, rng: np.random.Generator) -> str:
    """About 5 words: the target's looks."""
    adjs = [v for _, v in desc.target.attributes]
    listed = ", ".join(adjs) + " " + w.cat
    options = (
        f"{_cap(listed if w.plural else _article(listed))}.",
        f"{_cap(', '.join(adjs))}.",
        f"The {w.cat} {w.be} {_join(adjs)}.",
        f"{w.it_is} {_join(adjs)}.",
    )
    return _pick(rng, options)


def relations_part(desc: Description, w: _Wording, rng: np.random.Generator) -> str:
    """About 10 words: the target's relations to nearby objects."""
    rels = _relations(desc, rng)
    subject = _pick(rng, (w.it_is, w.it_is, f"The {w.cat} {w.be}", "", "", ""))
    return f"{subject} {rels}." if subject else f"{_cap(rels)}."


def region_part(desc: Description, w: _Wording, rng: np.random.Generator) -> str:
    """About 9 words: the room, its storey and notable objects."""
    region = _region(desc, w, rng)
    options = (
        f"The {w.cat} {w.be} in {region}.",
        f"{w.it} {w.verb(_pick(rng, BE_IN))} {region}.",
        f"{w.it_is} in {region}.",
        f"In {region}.",
        f"In {region}.",
    )
    return _pick(rng, options)


def nearby_part(desc: Description, w: _Wording, rng: np.random.Generator) -> str:
    """About 11 words: the rooms next to the target's room."""
    room = w.region
    if desc.floor is not None and rng.random() < 0.1:
        room = f"{w.region} on {_floor(desc)}"
    if not w.nearby:
        return f"The {room} has no other rooms next to it."
    near = _join(list(w.nearby))
    options = (
        f"The {room} is {_pick(rng, NEAR)} {near}.",
        f"This {room} is {_pick(rng, NEAR)} {near}.",
        f"Next to the {room}, you will find {near}.",
        f"The {room} is {_pick(rng, NEAR)} {near} in this house.",
        f"Walking out of the {room}, you will reach {near}.",
        f"Near the {room}, you can also find {near}.",
        f"From the {room} you can walk straight to {near}.",
        f"If you leave the {room}, you can walk into {near}.",
    )
    return _pick(rng, options)


def _near_sentence(room: str, near: str, rng: np.random.Generator) -> str:
    """'The bedroom is next to a bathroom.' and longer variants (for the full description)."""
    options = (
        f"The {room} is {_pick(rng, NEAR)} {near}.",
        f"The {room} is {_pick(rng, NEAR)} {near} in this house.",
        f"Walking out of the {room}, you will reach {near}.",
        f"Near the {room}, you can also find {near}.",
        f"From the {room} you can walk straight to {near}.",
    )
    return _pick(rng, options)


def full_part(desc: Description, w: _Wording, rng: np.random.Generator) -> str:
    """At most three sentences combining every part."""
    obj = _object_np(desc, w, rng)
    rels = _relations(desc, rng)
    region = _region(desc, w, rng, short_floor=0.0)
    near = _join(list(w.nearby))
    near_sentence = " " + _near_sentence(w.region, near, rng) if near else ""
    intro = _pick(rng, INTROS)
    be_in = w.verb(_pick(rng, BE_IN))
    choice = int(rng.integers(5))
    if choice == 0:
        return f"{intro} {obj} {rels}. {w.it} {be_in} {region}.{near_sentence}"
    if choice == 1:
        return f"In {region}, there {w.be} {obj} {rels}.{near_sentence}"
    if choice == 2:
        tail = f", {_pick(rng, NEAR)} {near}" if near else ""
        return f"{intro} {obj} in {region}{tail}. The {w.cat} {w.be} {rels}."
    if choice == 3:
        has = rng.random() >= 0.5 and not desc.traits  # "the room with two lamps has ..." reads badly
        first = f"{_cap(region)} has {obj}." if has else f"There {w.be} {obj} in {region}."
        return f"{first} The {w.cat} {w.be} {rels}.{near_sentence}"
    tail = " " + _near_sentence("room", near, rng) if near else ""
    return f"{intro} {obj}, which {be_in} {region}. {w.it_is} {rels}.{tail}"


def render(desc: Description, rng: np.random.Generator) -> tuple[str, str, str, str, str]:
    """The five FAO parts (attributes, relations, region, nearby_region, full)."""
    w = _wording(desc, rng)
    return (
        attributes_part(desc, w, rng),
        relations_part(desc, w, rng),
        region_part(desc, w, rng),
        nearby_part(desc, w, rng),
        full_part(desc, w, rng),
    )
