"""What generated houses are made of: room types, object categories and their attributes.

Category names follow Matterport3D/REVERIE raw names (``#`` joins words, e.g.
``coffee#table``); room types follow Matterport3D's region list.
"""

from __future__ import annotations

from dataclasses import dataclass

COLORS = {
    "wood": ("brown", "dark brown", "light brown", "black", "white"),
    "fabric": ("grey", "blue", "red", "green", "beige", "white", "black", "yellow"),
    "bright": ("white", "black", "grey", "silver", "red", "blue"),
    "ceramic": ("white", "beige", "grey"),
    "art": ("colorful", "black and white", "blue", "red", "green", "golden"),
    "plant": ("green", "dark green"),
    "metal": ("silver", "black", "white", "golden"),
}
MATERIALS = {
    "wood": ("wooden",),
    "fabric": ("fabric", "leather", "velvet"),
    "bright": ("metal", "plastic", "wooden"),
    "ceramic": ("ceramic", "porcelain", "marble"),
    "art": ("framed", "canvas", "glass"),
    "plant": ("potted", "ceramic", "plastic"),
    "metal": ("metal", "glass", "plastic"),
}


@dataclass(frozen=True)
class Category:
    """An object category: its typical size (w, d, h metres), how it is placed, and its looks."""

    name: str
    size: tuple[float, float, float]
    place: str  # wall | center | hang | ceiling | on:<cats> | beside:<cat> | front:<cat> | around:<cat> | above:<cat>
    palette: str = "wood"
    shapes: tuple[str, ...] = ("rectangular", "square")
    height: float = 0.0  # hang height of the box centre (hang / above)

    @property
    def word(self) -> str:
        """The name as words (``coffee#table`` -> ``coffee table``)."""
        return self.name.replace("#", " ")


def _c(name, size, place, palette="wood", shapes=("rectangular", "square"), height=0.0) -> Category:
    return Category(name, size, place, palette, tuple(shapes), height)


CATEGORIES: dict[str, Category] = {
    c.name: c
    for c in (
        _c("bed", (1.6, 2.0, 0.6), "wall", "fabric"),
        _c("pillow", (0.5, 0.35, 0.15), "on:bed,sofa,couch,armchair", "fabric", ("square", "rectangular", "round")),
        _c("nightstand", (0.5, 0.45, 0.55), "beside:bed"),
        _c("lamp", (0.3, 0.3, 0.5), "on:nightstand,desk,side#table,dresser", "metal", ("round", "tall", "curved")),
        _c("dresser", (1.2, 0.5, 0.9), "wall"),
        _c("wardrobe", (1.2, 0.6, 2.0), "wall"),
        _c("chair", (0.5, 0.5, 0.9), "front:desk", "wood", ("square", "curved")),
        _c("picture", (0.8, 0.04, 0.6), "above:bed,sofa,couch,dresser,bench", "art", ("rectangular", "square"), 1.7),
        _c("painting", (1.0, 0.04, 0.7), "hang", "art", ("rectangular", "square"), 1.6),
        _c("mirror", (0.6, 0.04, 0.9), "above:sink,dresser", "metal", ("rectangular", "round", "oval"), 1.6),
        _c("window", (1.2, 0.1, 1.2), "hang", "bright", ("rectangular", "square"), 1.5),
        _c("curtain", (1.4, 0.1, 2.2), "hang", "fabric", ("long",), 1.2),
        _c("plant", (0.4, 0.4, 0.9), "corner", "plant", ("tall", "round", "bushy")),
        _c("rug", (2.0, 1.4, 0.02), "center", "fabric", ("rectangular", "round")),
        _c("toilet", (0.4, 0.7, 0.8), "wall", "ceramic", ("round", "oval")),
        _c("sink", (0.6, 0.5, 0.2), "on:countertop,bath#cabinet", "ceramic", ("round", "square", "oval")),
        _c("bath#cabinet", (0.9, 0.5, 0.85), "wall", "wood"),
        _c("bathtub", (1.6, 0.75, 0.55), "wall", "ceramic", ("rectangular", "oval")),
        _c("shower", (0.9, 0.9, 2.0), "corner", "metal", ("square", "curved")),
        _c("towel", (0.5, 0.05, 0.7), "hang", "fabric", ("folded", "long"), 1.2),
        _c("trash#can", (0.3, 0.3, 0.45), "corner", "metal", ("round", "square")),
        _c("kitchen#cabinet", (1.2, 0.6, 0.9), "wall", "wood"),
        _c("countertop", (2.0, 0.65, 0.92), "wall", "ceramic", ("long", "rectangular")),
        _c("refrigerator", (0.8, 0.7, 1.8), "wall", "bright", ("tall", "rectangular")),
        _c("stove", (0.7, 0.6, 0.92), "wall", "bright", ("square", "rectangular")),
        _c("microwave", (0.5, 0.35, 0.3), "on:countertop", "bright", ("rectangular", "square")),
        _c("stool", (0.4, 0.4, 0.75), "front:countertop", "wood", ("round", "square")),
        _c("table", (1.6, 0.9, 0.75), "center", "wood", ("rectangular", "round", "square", "oval")),
        _c("dining#chair", (0.45, 0.5, 0.95), "around:table", "wood", ("square", "curved")),
        _c("vase", (0.2, 0.2, 0.35), "on:table,coffee#table,shelf,dresser,side#table", "ceramic", ("round", "tall")),
        _c("light", (0.5, 0.5, 0.3), "ceiling", "metal", ("round", "square")),
        _c("sofa", (2.0, 0.9, 0.85), "wall", "fabric", ("long", "curved", "rectangular")),
        _c("couch", (1.8, 0.9, 0.85), "wall", "fabric", ("long", "curved")),
        _c("armchair", (0.85, 0.85, 0.9), "beside:sofa,couch", "fabric", ("square", "round")),
        _c("coffee#table", (1.1, 0.6, 0.45), "front:sofa,couch", "wood", ("rectangular", "round", "oval")),
        _c("side#table", (0.5, 0.5, 0.55), "beside:sofa,couch,armchair", "wood", ("round", "square")),
        _c("tv", (1.2, 0.08, 0.7), "hang", "bright", ("rectangular", "flat"), 1.3),
        _c("shelf", (1.0, 0.35, 1.8), "wall", "wood", ("tall", "rectangular")),
        _c("book", (0.25, 0.18, 0.04), "on:shelf,desk,coffee#table,nightstand", "art", ("rectangular", "thick")),
        _c("fireplace", (1.5, 0.5, 1.1), "wall", "ceramic", ("rectangular", "square")),
        _c("desk", (1.3, 0.7, 0.75), "wall", "wood"),
        _c("computer", (0.5, 0.2, 0.4), "on:desk", "bright", ("rectangular", "flat")),
        _c("cabinet", (1.0, 0.5, 1.0), "wall", "wood"),
        _c("bench", (1.3, 0.45, 0.45), "wall", "wood", ("long", "rectangular")),
        _c(
            "decoration",
            (0.3, 0.3, 0.4),
            "on:cabinet,shelf,table,dresser,side#table",
            "art",
            ("round", "curved", "tall"),
        ),
        _c("basket", (0.45, 0.35, 0.35), "corner", "fabric", ("round", "rectangular")),
        _c("box", (0.5, 0.4, 0.35), "corner", "bright", ("square", "rectangular")),
        _c("clothes", (0.6, 0.4, 0.9), "wall", "fabric", ("long", "folded")),
        _c("washing#machine", (0.6, 0.6, 0.85), "wall", "bright", ("square",)),
        _c("dryer", (0.6, 0.6, 0.85), "wall", "bright", ("square",)),
        _c("car", (1.8, 4.3, 1.45), "center", "bright", ("long",)),
        _c("bicycle", (0.6, 1.7, 1.0), "wall", "metal", ("long",)),
        _c("treadmill", (0.8, 1.8, 1.3), "wall", "bright", ("long",)),
        _c("exercise#machine", (1.0, 1.4, 1.6), "wall", "metal", ("tall", "square")),
        _c("mat", (1.8, 0.7, 0.02), "center", "fabric", ("rectangular", "long")),
        _c("railing", (0.1, 2.5, 1.0), "wall", "metal", ("long",)),
        _c("coat#rack", (0.5, 0.5, 1.8), "corner", "metal", ("tall",)),
        _c("piano", (1.5, 0.6, 1.2), "wall", "wood", ("rectangular",)),
    )
}

#: Per room type: (category, min count, max count, probability the category appears).
ROOM_CONTENTS: dict[str, tuple[tuple[str, int, int, float], ...]] = {
    "bedroom": (
        ("bed", 1, 1, 1.0),
        ("pillow", 2, 4, 0.95),
        ("nightstand", 1, 2, 0.85),
        ("lamp", 1, 2, 0.8),
        ("dresser", 1, 1, 0.5),
        ("wardrobe", 1, 1, 0.5),
        ("picture", 1, 2, 0.7),
        ("window", 1, 2, 0.8),
        ("curtain", 1, 1, 0.5),
        ("rug", 1, 1, 0.4),
        ("plant", 1, 1, 0.3),
        ("mirror", 1, 1, 0.4),
        ("light", 1, 1, 0.6),
    ),
    "bathroom": (
        ("toilet", 1, 1, 0.9),
        ("bath#cabinet", 1, 1, 0.9),
        ("sink", 1, 2, 0.95),
        ("mirror", 1, 1, 0.9),
        ("bathtub", 1, 1, 0.6),
        ("shower", 1, 1, 0.5),
        ("towel", 1, 3, 0.9),
        ("trash#can", 1, 1, 0.5),
        ("window", 1, 1, 0.4),
        ("light", 1, 1, 0.5),
        ("plant", 1, 1, 0.2),
    ),
    "toilet": (
        ("toilet", 1, 1, 1.0),
        ("bath#cabinet", 1, 1, 0.7),
        ("sink", 1, 1, 0.9),
        ("mirror", 1, 1, 0.7),
        ("towel", 1, 2, 0.7),
        ("trash#can", 1, 1, 0.4),
        ("light", 1, 1, 0.5),
    ),
    "kitchen": (
        ("countertop", 1, 2, 1.0),
        ("kitchen#cabinet", 1, 3, 0.9),
        ("sink", 1, 1, 0.9),
        ("refrigerator", 1, 1, 0.9),
        ("stove", 1, 1, 0.8),
        ("microwave", 1, 1, 0.6),
        ("stool", 1, 3, 0.6),
        ("window", 1, 2, 0.7),
        ("plant", 1, 1, 0.3),
        ("light", 1, 2, 0.7),
        ("trash#can", 1, 1, 0.5),
        ("vase", 1, 1, 0.2),
    ),
    "dining room": (
        ("table", 1, 1, 1.0),
        ("dining#chair", 2, 6, 1.0),
        ("light", 1, 1, 0.9),
        ("picture", 1, 2, 0.7),
        ("cabinet", 1, 1, 0.6),
        ("vase", 1, 1, 0.6),
        ("plant", 1, 1, 0.5),
        ("window", 1, 2, 0.7),
        ("decoration", 1, 1, 0.4),
    ),
    "living room": (
        ("sofa", 1, 1, 1.0),
        ("pillow", 1, 3, 0.8),
        ("coffee#table", 1, 1, 0.9),
        ("armchair", 1, 2, 0.7),
        ("side#table", 1, 1, 0.5),
        ("lamp", 1, 1, 0.5),
        ("tv", 1, 1, 0.7),
        ("picture", 1, 2, 0.8),
        ("plant", 1, 2, 0.6),
        ("window", 1, 2, 0.8),
        ("curtain", 1, 1, 0.5),
        ("rug", 1, 1, 0.6),
        ("fireplace", 1, 1, 0.3),
        ("shelf", 1, 1, 0.4),
        ("vase", 1, 1, 0.4),
        ("light", 1, 1, 0.6),
    ),
    "family room": (
        ("couch", 1, 1, 1.0),
        ("pillow", 1, 3, 0.8),
        ("coffee#table", 1, 1, 0.7),
        ("armchair", 1, 1, 0.5),
        ("tv", 1, 1, 0.9),
        ("shelf", 1, 2, 0.6),
        ("book", 1, 3, 0.4),
        ("picture", 1, 1, 0.6),
        ("plant", 1, 1, 0.4),
        ("window", 1, 2, 0.7),
        ("rug", 1, 1, 0.5),
        ("light", 1, 1, 0.5),
        ("piano", 1, 1, 0.2),
    ),
    "lounge": (
        ("sofa", 1, 1, 0.8),
        ("armchair", 1, 2, 0.9),
        ("side#table", 1, 2, 0.7),
        ("lamp", 1, 1, 0.6),
        ("painting", 1, 2, 0.8),
        ("plant", 1, 2, 0.6),
        ("window", 1, 2, 0.6),
        ("rug", 1, 1, 0.5),
        ("decoration", 1, 1, 0.4),
        ("piano", 1, 1, 0.3),
        ("light", 1, 1, 0.5),
    ),
    "office": (
        ("desk", 1, 1, 1.0),
        ("chair", 1, 1, 1.0),
        ("computer", 1, 1, 0.8),
        ("lamp", 1, 1, 0.6),
        ("shelf", 1, 2, 0.8),
        ("book", 1, 3, 0.7),
        ("cabinet", 1, 1, 0.4),
        ("plant", 1, 1, 0.4),
        ("picture", 1, 1, 0.6),
        ("window", 1, 1, 0.7),
        ("light", 1, 1, 0.5),
    ),
    "hallway": (
        ("picture", 1, 3, 0.8),
        ("painting", 1, 1, 0.3),
        ("light", 1, 2, 0.8),
        ("plant", 1, 1, 0.4),
        ("bench", 1, 1, 0.3),
        ("cabinet", 1, 1, 0.3),
        ("decoration", 1, 1, 0.3),
        ("mirror", 1, 1, 0.2),
    ),
    "entryway": (
        ("bench", 1, 1, 0.7),
        ("coat#rack", 1, 1, 0.7),
        ("mirror", 1, 1, 0.5),
        ("plant", 1, 1, 0.6),
        ("picture", 1, 1, 0.6),
        ("cabinet", 1, 1, 0.5),
        ("decoration", 1, 1, 0.4),
        ("light", 1, 1, 0.7),
        ("basket", 1, 1, 0.3),
    ),
    "closet": (
        ("shelf", 1, 2, 0.9),
        ("clothes", 1, 2, 0.9),
        ("box", 1, 2, 0.7),
        ("basket", 1, 1, 0.5),
        ("light", 1, 1, 0.4),
    ),
    "laundry room": (
        ("washing#machine", 1, 1, 1.0),
        ("dryer", 1, 1, 0.8),
        ("cabinet", 1, 1, 0.6),
        ("basket", 1, 2, 0.8),
        ("sink", 1, 1, 0.4),
        ("countertop", 1, 1, 0.5),
        ("towel", 1, 1, 0.4),
        ("light", 1, 1, 0.5),
    ),
    "garage": (
        ("car", 1, 1, 0.8),
        ("bicycle", 1, 2, 0.6),
        ("shelf", 1, 2, 0.8),
        ("box", 1, 3, 0.8),
        ("cabinet", 1, 1, 0.6),
        ("trash#can", 1, 1, 0.5),
        ("light", 1, 1, 0.6),
    ),
    "gym": (
        ("treadmill", 1, 1, 0.9),
        ("exercise#machine", 1, 2, 0.8),
        ("mat", 1, 2, 0.8),
        ("mirror", 1, 1, 0.7),
        ("bench", 1, 1, 0.5),
        ("tv", 1, 1, 0.4),
        ("window", 1, 1, 0.5),
        ("light", 1, 1, 0.5),
    ),
    "stairs": (("railing", 1, 1, 1.0), ("picture", 1, 1, 0.5), ("plant", 1, 1, 0.3), ("light", 1, 1, 0.6)),
}

#: Room types by floor: ground floor and upper floors, with weights (big rooms first).
GROUND_ROOMS = (
    ("living room", 3.0),
    ("kitchen", 3.0),
    ("dining room", 2.5),
    ("family room", 1.5),
    ("office", 1.2),
    ("lounge", 1.0),
    ("garage", 0.8),
    ("gym", 0.5),
    ("bedroom", 0.8),
)
UPPER_ROOMS = (("bedroom", 4.0), ("office", 1.2), ("family room", 0.8), ("lounge", 0.8), ("gym", 0.5))
SMALL_ROOMS = (("bathroom", 3.0), ("toilet", 1.5), ("closet", 2.0), ("laundry room", 1.0))
SMALL_AREA = 7.5  # m^2: rooms below this get a small-room type

#: Categories that are never chosen as targets (structure rather than objects).
NOT_TARGETS = frozenset({"window", "light", "railing", "curtain", "rug"})

ORDINALS = ("first", "second", "third", "fourth")
