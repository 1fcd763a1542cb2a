"""egosim: infant keypoint sessions retargeted onto humanoid embodiments, replayed into first-person streams."""

__version__ = "0.1.0"

__all__ = ["__version__"]
