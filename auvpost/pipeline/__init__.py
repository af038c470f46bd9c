"""Declared pipelines over many dives: stages, the runner, and the engines that run it."""
