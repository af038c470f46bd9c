"""Photogrammetry (`auvpost reconstruct`): SfM with pycolmap, SGBM depth fused in a TSDF, a textured mesh, and its
accuracy against the truth (ALGORITHMS.md §5)."""
