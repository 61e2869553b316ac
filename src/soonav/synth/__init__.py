"""soonav.synth: generated houses and the embedded default benchmark ``fao-synth``.

Houses, objects and FAO episodes are written in the Matterport3D / REVERIE / FAO formats,
so everything downstream reads a generated benchmark exactly as it reads real data.
"""

from soonav.synth.benchmark import SPLITS, benchmark_dir, ensure_benchmark, generate_benchmark
from soonav.synth.config import PRESETS, SynthConfig, preset_config

__all__ = [
    "PRESETS",
    "SPLITS",
    "SynthConfig",
    "benchmark_dir",
    "ensure_benchmark",
    "generate_benchmark",
    "preset_config",
]
