"""A simulated mechanical scanning sonar: one rotating beam with a vertical aperture, its echo per range bin from
ray casting (beam pattern, incidence, speckle), a noise floor, the head's ring-down and a weaker multipath echo;
and the driver's own scan-line message, registered with its definition so the log describes itself."""

from __future__ import annotations

import numpy as np
from rosbags.typesys import get_types_from_msg

from auvpost.sim.config import ScanningSonarConfig
from auvpost.sim.scene import STEEL
from auvpost.sim.sensors import RayScene

SCAN_LINE_TYPE = "scanning_sonar_msgs/msg/ScanLine"
SCAN_LINE_DEFINITION = """
# One scan line of a mechanical scanning sonar, as its driver publishes it
std_msgs/Header header
float32 head_angle
float32 range
float32 sound_speed
float32 gain
uint8[] data
"""
# head_angle: gradians (0–400) counter-clockwise from the head's x axis; range: m, the far edge of the last bin;
# data: the intensity of each range bin, from the head out.

BEAM_SAMPLES = (9, 15)  # rays across the beam: horizontal (over ±1.5 beamwidths), vertical (over the aperture)


def scan_line_types() -> dict:
    return get_types_from_msg(SCAN_LINE_DEFINITION, SCAN_LINE_TYPE)


def bin_centres(cfg: ScanningSonarConfig) -> np.ndarray:
    """m from the head of each bin's centre; bin i spans [i, i + 1] · range / bins."""
    return (np.arange(cfg.bins) + 0.5) * (cfg.range / cfg.bins)


class ScanningSonar:
    """Scan lines of a head at a fixed pose (world ← head, 4 × 4), rotating about its z axis."""

    def __init__(self, rays: RayScene, cfg: ScanningSonarConfig, world_from_head: np.ndarray) -> None:
        self.rays, self.cfg = rays, cfg
        self.rotation, self.origin = world_from_head[:3, :3], world_from_head[:3, 3]
        bw = np.deg2rad(cfg.horizontal_beamwidth_deg)
        h = np.linspace(-1.5 * bw, 1.5 * bw, BEAM_SAMPLES[0])
        v = np.linspace(-0.5, 0.5, BEAM_SAMPLES[1]) * np.deg2rad(cfg.vertical_aperture_deg)
        self._h, self._v = (a.ravel() for a in np.meshgrid(h, v))
        weight = np.exp(-0.5 * (self._h / (bw / 2.3548)) ** 2)  # Gaussian, its full width at half power = bw
        self._weight = weight / weight.sum()  # a wall filling the beam at normal incidence echoes echo_level in all

    def angle(self, step: int) -> float:
        """rad of the head at a step, counter-clockwise from its x axis."""
        return 2.0 * np.pi * (step % self.cfg.steps_per_turn) / self.cfg.steps_per_turn

    def profile(self, step: int, rng: np.random.Generator) -> np.ndarray:
        """The scan line's intensities (uint8 per bin, from the head out) at a head step."""
        cfg = self.cfg
        a = self.angle(step) + self._h
        dirs_head = np.stack([np.cos(a) * np.cos(self._v), np.sin(a) * np.cos(self._v), np.sin(self._v)], axis=1)
        dirs = dirs_head @ self.rotation.T
        hit = self.rays.cast(self.origin[None], dirs)
        size = cfg.range / cfg.bins
        k = np.floor(hit["t"] / size)
        inside = hit["hit"] & (k < cfg.bins)
        cos_inc = np.abs(np.sum(hit["normal"] * dirs, axis=1))
        strength = np.where(hit["material"] == STEEL, 1.3, 1.0) * cos_inc  # a Lambertian wall, steel brighter
        echo = np.bincount(k[inside].astype(int), weights=(self._weight * strength)[inside], minlength=cfg.bins)
        echo = cfg.echo_level * echo * rng.rayleigh(np.sqrt(2.0 / np.pi), cfg.bins)  # speckle, mean 1
        first = int(np.argmax(echo > 0)) if echo.any() else cfg.bins
        multipath = np.zeros(cfg.bins)
        if first < cfg.bins:  # the echo again from twice its range, weaker
            src = np.arange(first, cfg.bins)
            dst = 2 * src + 1
            keep = dst < cfg.bins
            multipath[dst[keep]] = cfg.multipath * echo[src[keep]]
        r = bin_centres(cfg)
        out = echo + multipath + cfg.ringdown * np.exp(-r / cfg.ringdown_length) + rng.rayleigh(cfg.noise, cfg.bins)
        return np.clip(np.round(out), 0, 255).astype(np.uint8)
