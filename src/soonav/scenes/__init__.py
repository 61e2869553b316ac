"""Houses: navigation graphs, geometry and per-viewpoint objects."""

from soonav.scenes.graph import NavGraph
from soonav.scenes.mp3d import GraphStore, load_connectivity

__all__ = ["GraphStore", "NavGraph", "load_connectivity"]
