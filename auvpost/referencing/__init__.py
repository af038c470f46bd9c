"""Stereo referencing of the vehicle to an object with a known characteristic-point model (ALGORITHMS.md §4)."""
