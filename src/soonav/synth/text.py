"""Writing a structured description as the five FAO parts, with varied templates and synonyms.

Parts: attributes, relations, region, nearby region, and a full description of at most
three sentences combining them. Category and attribute words are written exactly as the
object files name them (``coffee#table`` -> "coffee table"), so language stays grounded in
what the object features show.
"""

from __future__ import annotations

import numpy as np

from soonav.synth.catalog import ORDINALS
from soonav.synth.resolve import Description, Mention, Relation

NUMBERS = {2: "two", 3: "three", 4: "four"}
REL_PHRASES = {
    "on": ("on the {o}", "on top of the {o}", "placed on the {o}", "sitting on the {o}"),
    "under": ("underneath the {o}", "supporting the {o}", "under the {o}"),
    "above": ("above the {o}", "over the {o}", "hanging above the {o}"),
    "below": ("below the {o}", "under the {o}", "beneath the {o}"),
    "in front of": ("in front of the {o}", "just in front of the {o}", "right in front of the {o}"),
    "next to": ("next to the {o}", "beside the {o}", "close to the {o}", "right next to the {o}"),
    "left of": ("to the left of the {o}", "on the left side of the {o}", "left of the {o}"),
    "right of": ("to the right of the {o}", "on the right side of the {o}", "right of the {o}"),
}
INTROS = ("I want to find", "Please find", "Find", "Go to", "Look for", "Navigate to", "Search for", "I am looking for")
NEAR = ("next to", "near", "close to", "beside", "connected to", "adjacent to", "right by")
BE_IN = ("is in", "is located in", "can be found in", "stands in", "is placed in", "is set in")


def _pick(rng: np.random.Generator, options) -> str:
    return str(options[int(rng.integers(len(options)))])


def _article(phrase: str) -> str:
    return ("an " if phrase[0] in "aeiou" else "a ") + phrase


def _join(words: list[str]) -> str:
    if len(words) <= 1:
        return "".join(words)
    return ", ".join(words[:-1]) + " and " + words[-1]


def _cap(text: str) -> str:
    return text[:1].upper() + text[1:]


def _word(category: str) -> str:
    return category.replace("#", " ")


def _plural(category: str) -> str:
    word = _word(category)
    if word.endswith(("s", "sh", "ch")):
        return word + "es"
    if word == "shelf":
        return "shelves"
    return word + "s"


def _mention(m: Mention) -> str:
    adjs = [v for _, v in m.attributes]
    return " ".join([*adjs, _word(m.category)])


def _object_np(desc: Description, rng: np.random.Generator) -> str:
    adjs = [v for _, v in desc.target.attributes]
    sep = ", " if rng.random() < 0.5 else " "
    return (
        _article(sep.join(adjs) + " " + _word(desc.target.category)) if adjs else _article(_word(desc.target.category))
    )


def _relation(rel: Relation, rng: np.random.Generator) -> str:
    return _pick(rng, REL_PHRASES[rel.kind]).format(o=_mention(rel.other))


def _trait(m: Mention, rng: np.random.Generator) -> str:
    if m.count is not None:
        return _pick(rng, ("with {n} {p}", "that has {n} {p}", "containing {n} {p}")).format(
            n=NUMBERS[m.count], p=_plural(m.category)
        )
    return _pick(rng, ("with {a}", "that has {a}", "where there is {a}")).format(a=_article(_mention(m)))


def _region(desc: Description, rng: np.random.Generator) -> str:
    """'the bedroom on the second floor with a blue rug' (no verb)."""
    out = f"the {desc.region}"
    if desc.floor is not None:
        out += f" on the {ORDINALS[desc.floor]} floor"
    traits = [_trait(t, rng) for t in desc.traits]
    if traits:
        out += " " + " and ".join(traits)
    return out


def _nearby(desc: Description) -> list[str]:
    return ["the stairs" if n == "stairs" else _article(n) for n in desc.nearby]


def attributes_part(desc: Description, rng: np.random.Generator) -> str:
    """About 5 words: the target's looks."""
    adjs = [v for _, v in desc.target.attributes]
    cat = _word(desc.target.category)
    options = (
        f"{_cap(_article(', '.join(adjs) + ' ' + cat))}.",
        f"{_cap(', '.join(adjs))}.",
        f"The {cat} is {_join(adjs)}.",
        f"It is {_join(adjs)}.",
    )
    return _pick(rng, options)


def relations_part(desc: Description, rng: np.random.Generator) -> str:
    """About 10 words: the target's relations to nearby objects."""
    rels = [_relation(r, rng) for r in desc.relations]
    cat = _word(desc.target.category)
    subject = _pick(rng, ("It is", "It is", f"The {cat} is"))
    return f"{subject} {_join(rels)}."


def region_part(desc: Description, rng: np.random.Generator) -> str:
    """About 9 words: the room, its storey and notable objects."""
    cat = _word(desc.target.category)
    region = _region(desc, rng)
    options = (f"The {cat} is in {region}.", f"It {_pick(rng, BE_IN)} {region}.", f"In {region}.", f"In {region}.")
    return _pick(rng, options)


def nearby_part(desc: Description, rng: np.random.Generator) -> str:
    """About 11 words: the rooms next to the target's room."""
    if not desc.nearby:
        return f"The {desc.region} has no other rooms next to it."
    near = _join(_nearby(desc))
    options = (
        f"The {desc.region} is {_pick(rng, NEAR)} {near}.",
        f"This {desc.region} is {_pick(rng, NEAR)} {near}.",
        f"Next to the {desc.region} there is {near}.",
        f"The {desc.region} is {_pick(rng, NEAR)} {near} in this house.",
        f"Walking out of the {desc.region}, you reach {near}.",
        f"Near the {desc.region}, you can also find {near}.",
        f"From the {desc.region} you can walk to {near}.",
    )
    return _pick(rng, options)


def full_part(desc: Description, rng: np.random.Generator) -> str:
    """At most three sentences combining every part."""
    obj = _object_np(desc, rng)
    rels = _join([_relation(r, rng) for r in desc.relations])
    region = _region(desc, rng)
    near = _join(_nearby(desc)) if desc.nearby else ""
    near_sentence = f" The {desc.region} is {_pick(rng, NEAR)} {near}." if near else ""
    intro = _pick(rng, INTROS)
    choice = int(rng.integers(5))
    if choice == 0:
        return f"{intro} {obj} {rels}. It {_pick(rng, BE_IN)} {region}.{near_sentence}"
    if choice == 1:
        return f"In {region}, there is {obj} {rels}.{near_sentence}"
    if choice == 2:
        tail = f", {_pick(rng, NEAR)} {near}" if near else ""
        return f"{intro} {obj} in {region}{tail}. The {_word(desc.target.category)} is {rels}."
    if choice == 3:
        cat = _word(desc.target.category)
        first = f"There is {obj} in {region}." if rng.random() < 0.5 else f"{_cap(region)} has {obj}."
        return f"{first} The {cat} is {rels}.{near_sentence}"
    tail = f" The room is {_pick(rng, NEAR)} {near}." if near else ""
    return f"{intro} {obj}, which {_pick(rng, BE_IN)} {region}. It is {rels}.{tail}"


def render(desc: Description, rng: np.random.Generator) -> tuple[str, str, str, str, str]:
    """The five FAO parts (attributes, relations, region, nearby_region, full)."""
    return (
        attributes_part(desc, rng),
        relations_part(desc, rng),
        region_part(desc, rng),
        nearby_part(desc, rng),
        full_part(desc, rng),
    )
