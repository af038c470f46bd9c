"""auvpost: offline post-processing of AUV inspection dives."""

__version__ = "0.1.0"
