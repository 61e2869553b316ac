"""Episodes and the file formats that hold them (FAO/SOON, DUET, R2R, REVERIE)."""

from soonav.datasets.episode import PARTS, Episode, FaoItem, Target

__all__ = ["PARTS", "Episode", "FaoItem", "Target"]
