"""Motion representation: the state layout, canonical frames, training windows."""
from primal.motion.layout import FPS, LAYOUT, StateLayout

__all__ = ["FPS", "LAYOUT", "StateLayout"]
