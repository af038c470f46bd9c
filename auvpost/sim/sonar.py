"""Simulated acoustic imagers, by ray casting: a mechanical scanning sonar (one rotating beam), a forward-looking
imaging sonar (a fan of beams) and a side-scan. Each beam is a bundle of rays over its width and vertical
aperture; a bin holds the echo of the rays whose range falls in it (beam pattern, incidence, speckle), over a
noise floor, the head's ring-down and a weaker multipath echo. Also the scanning sonar's and the side-scan's
driver messages, registered with their definitions so the log describes itself."""

from __future__ import annotations

import numpy as np
from rosbags.typesys import get_types_from_msg

from auvpost.sim.config import EchoConfig, ImagingSonarConfig, ScanningSonarConfig, SidescanSimConfig
from auvpost.sim.scene import SAND, STEEL
from auvpost.sim.sensors import RayScene
from auvpost.sim.texture import fbm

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

SIDESCAN_TYPE = "sidescan_msgs/msg/SidescanPing"
SIDESCAN_DEFINITION = """
# One ping of a side-scan sonar, as its driver publishes it
std_msgs/Header header
float32 frequency
float32 sound_speed
float32 sample_interval
uint16[] port
uint16[] starboard
"""
# frequency: kHz; sound_speed: m/s; sample_interval: s of two-way travel time per sample; port: the port channel's
# samples from the far range in to nadir (as the payload's XTF stores them); starboard: from nadir out.
SIDESCAN_TOPIC = "/sidescan/ping"


def sidescan_declaration() -> dict:
    """The ingest.custom entry a vehicle's configuration carries for the simulated side-scan driver's topic."""
    return {"topic": SIDESCAN_TOPIC, "kind": "sidescan", "port": "port", "port_order": "far_in",
            "starboard": "starboard", "sample_interval": "sample_interval", "sound_speed": "sound_speed",
            "frequency": "frequency"}


BEAM_SAMPLES = (9, 15)  # rays across a beam: horizontal (over ±1.5 beamwidths), vertical (over the aperture)


def scan_line_types() -> dict:
    return get_types_from_msg(SCAN_LINE_DEFINITION, SCAN_LINE_TYPE)


def sidescan_types() -> dict:
    return get_types_from_msg(SIDESCAN_DEFINITION, SIDESCAN_TYPE)


def bin_centres(range_m: float, bins: int) -> np.ndarray:
    """m from the head of each bin's centre; bin i spans [i, i + 1] · range / bins."""
    return (np.arange(bins) + 0.5) * (range_m / bins)


class BeamBundle:
    """The rays of one beam about its axis: horizontal offsets h and elevations v (rad, head frame; the axis at
    elevation −tilt), with the beam pattern's weights (Gaussian across the width, whose full width at half power
    is the beamwidth; flat over the vertical aperture), summing to 1."""

    def __init__(self, beamwidth_deg: float, aperture_deg: float, *, samples: tuple[int, int] = BEAM_SAMPLES,
                 tilt_deg: float = 0.0) -> None:
        bw = np.deg2rad(beamwidth_deg)
        h = np.linspace(-1.5 * bw, 1.5 * bw, samples[0])
        v = np.linspace(-0.5, 0.5, samples[1]) * np.deg2rad(aperture_deg) - np.deg2rad(tilt_deg)
        self.h, self.v = (a.ravel() for a in np.meshgrid(h, v))
        self.spacing = (float(h[1] - h[0]), float(v[1] - v[0]))  # rad between rays across the width, the aperture
        weight = np.exp(-0.5 * (self.h / (bw / 2.3548)) ** 2)
        self.weight = weight / weight.sum()

    def directions(self, azimuths: np.ndarray) -> np.ndarray:
        """(3, beams, rays, 3): unit vectors in the head frame (x ahead, z up) of the rays of beams at azimuths
        about z, and their derivatives by azimuth and by elevation."""
        a = np.asarray(azimuths, float)[:, None] + self.h[None, :]
        cv, sv = np.cos(self.v)[None, :], np.broadcast_to(np.sin(self.v), a.shape)
        d = np.stack([np.cos(a) * cv, np.sin(a) * cv, sv], axis=-1)
        d_a = np.stack([-np.sin(a) * cv, np.cos(a) * cv, np.zeros(a.shape)], axis=-1)
        d_v = np.stack([-np.cos(a) * sv, -np.sin(a) * sv, np.broadcast_to(cv, a.shape)], axis=-1)
        return np.stack([d, d_a, d_v])


def echo_profiles(rays: RayScene, origin: np.ndarray, bundle: np.ndarray, weight: np.ndarray,
                  spacing: tuple[float, float], range_m: float, bins: int, cfg: EchoConfig,
                  rng: np.random.Generator, *, texture=None) -> np.ndarray:
    """(beams, bins) intensities of beams whose rays start at origin: bundle is (3, beams, rays, 3, world),
    each ray's direction and its derivatives by azimuth and elevation, rays `spacing` rad apart in each. A ray
    stands for the surface patch its share of the beam ensonifies: its echo (Lambertian, steel brighter, times its
    pattern weight, times texture(points, materials) where given: the seabed's backscatter) spreads over the
    range that patch spans, r · Σ |n · ∂d| δ / |n · d| — a bin where a wall faces the head, many where the beam
    grazes a seabed. Quantise with to_uint."""
    beams, k = bundle.shape[1:3]
    flat, d_a, d_v = (b.reshape(-1, 3) for b in bundle)
    hit = rays.cast(np.asarray(origin, float)[None], flat)
    size = range_m / bins
    t = np.where(hit["hit"], hit["t"], np.inf)
    n = hit["normal"]
    cos_inc = np.clip(np.abs(np.sum(n * flat, axis=1)), 1e-3, 1.0)
    slope = (np.abs(np.sum(n * d_a, axis=1)) * spacing[0] + np.abs(np.sum(n * d_v, axis=1)) * spacing[1]) / cos_inc
    spread = np.where(hit["hit"], np.where(hit["hit"], t, 0.0) * slope, 0.0)
    lo = np.floor((t - spread / 2) / size)
    hi = np.floor((t + spread / 2) / size)
    inside = hit["hit"] & (lo < bins)
    lo = np.maximum(lo[inside], 0).astype(np.int64)
    hi = np.clip(hi[inside], 0, bins - 1).astype(np.int64)
    energy = (np.where(hit["material"] == STEEL, 1.3, 1.0) * cos_inc * np.tile(weight, beams))[inside]
    if texture is not None:
        energy = energy * texture(origin + flat[inside] * t[inside, None], hit["material"][inside])
    density = energy / (hi - lo + 1)  # per bin of the patch's span
    row = np.repeat(np.arange(beams), k)[inside] * (bins + 1)
    diff = np.zeros(beams * (bins + 1))
    np.add.at(diff, row + lo, density)
    np.add.at(diff, row + hi + 1, -density)
    echo = np.cumsum(diff.reshape(beams, bins + 1), axis=1)[:, :bins]
    echo *= cfg.echo_level * rng.rayleigh(np.sqrt(2.0 / np.pi), echo.shape)  # speckle, mean 1
    if cfg.multipath > 0:  # the echo again from twice its range, weaker
        src = np.arange(bins)
        dst = 2 * src + 1
        keep = dst < bins
        multipath = np.zeros_like(echo)
        multipath[:, dst[keep]] = cfg.multipath * echo[:, src[keep]]
        echo += multipath
    r = bin_centres(range_m, bins)
    return echo + cfg.ringdown * np.exp(-r / cfg.ringdown_length) + rng.rayleigh(cfg.noise, echo.shape)


def to_uint(values: np.ndarray, dtype=np.uint8) -> np.ndarray:
    """Intensities rounded and clipped to an unsigned integer type (a sonar's 8- or 16-bit samples)."""
    return np.clip(np.round(values), 0, np.iinfo(dtype).max).astype(dtype)


class ScanningSonar:
    """Scan lines of a head at a fixed pose (world ← head, 4 × 4), rotating about its z axis."""

    def __init__(self, rays: RayScene, cfg: ScanningSonarConfig, world_from_head: np.ndarray) -> None:
        self.rays, self.cfg = rays, cfg
        self.rotation, self.origin = world_from_head[:3, :3], world_from_head[:3, 3]
        self.bundle = BeamBundle(cfg.horizontal_beamwidth_deg, cfg.vertical_aperture_deg)

    def angle(self, step: int) -> float:
        """rad of the head at a step, counter-clockwise from its x axis."""
        return 2.0 * np.pi * (step % self.cfg.steps_per_turn) / self.cfg.steps_per_turn

    def profile(self, step: int, rng: np.random.Generator) -> np.ndarray:
        """The scan line's intensities (uint8 per bin, from the head out) at a head step."""
        cfg = self.cfg
        dirs = self.bundle.directions(np.array([self.angle(step)])) @ self.rotation.T
        return to_uint(echo_profiles(self.rays, self.origin, dirs, self.bundle.weight, self.bundle.spacing, cfg.range,
                                     cfg.bins, cfg, rng)[0])


def fls_mount_rotation(tilt_deg: float) -> np.ndarray:
    """R_base←sonar of a forward-looking sonar (x ahead, z up, its beams in the x–y plane) pitched down by tilt."""
    a = np.deg2rad(tilt_deg)
    return np.array([[np.cos(a), 0.0, np.sin(a)], [0.0, 1.0, 0.0], [-np.sin(a), 0.0, np.cos(a)]])


class ImagingSonar:
    """Pings of a forward-looking imaging sonar mounted on the vehicle."""

    def __init__(self, rays: RayScene, cfg: ImagingSonarConfig) -> None:
        self.rays, self.cfg = rays, cfg
        self.r_bs = fls_mount_rotation(cfg.tilt_deg)
        self.mount = np.asarray(cfg.mount_xyz, float)
        half = np.deg2rad(cfg.fov_deg) / 2
        self.azimuths = np.linspace(-half, half, cfg.beams)
        self.bundle = BeamBundle(cfg.beamwidth_deg, cfg.vertical_aperture_deg)
        self.bins = bin_centres(cfg.range, cfg.bins)

    def beam_directions(self) -> np.ndarray:
        """(beams, 3) unit axes of the beams in the sonar frame."""
        return np.stack([np.cos(self.azimuths), np.sin(self.azimuths), np.zeros(len(self.azimuths))], axis=1)

    def image(self, r_wb: np.ndarray, position: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """(bins, beams) uint8 image at the vehicle pose (R_world←base, base origin in the world)."""
        cfg = self.cfg
        r_ws = r_wb @ self.r_bs
        dirs = self.bundle.directions(self.azimuths) @ r_ws.T
        origin = position + r_wb @ self.mount
        return to_uint(echo_profiles(self.rays, origin, dirs, self.bundle.weight, self.bundle.spacing, cfg.range,
                                     cfg.bins, cfg, rng).T)


class SideScan:
    """Pings of a side-scan sonar on the vehicle: a beam to each side (port +y, starboard −y of base_link),
    narrow along track, its wide vertical aperture tilted down; the seabed's backscatter varies with a texture."""

    def __init__(self, rays: RayScene, cfg: SidescanSimConfig, seed: int, range_m: float) -> None:
        self.rays, self.cfg, self.seed, self.range = rays, cfg, seed, range_m
        self.samples = int(round(range_m / cfg.sample_size))
        self.mount = np.asarray(cfg.mount_xyz, float)
        self.bundle = BeamBundle(cfg.beamwidth_deg, cfg.vertical_aperture_deg, samples=(3, cfg.rays),
                                 tilt_deg=cfg.tilt_deg)

    def _texture(self, points: np.ndarray, material: np.ndarray) -> np.ndarray:
        """Patches of coarser and finer sediment on the seabed (0.5–1.3), the structures as they are."""
        patch = 0.5 + 0.8 * fbm(points, seed=self.seed + 31, scale=12.0, octaves=3)
        return np.where(material == SAND, patch, 1.0)

    def ping(self, r_wb: np.ndarray, position: np.ndarray, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """(port, starboard) uint16 samples from nadir outwards at the vehicle pose (R_world←base, its origin)."""
        cfg = self.cfg
        origin = position + r_wb @ self.mount
        sides = []
        for azimuth in (np.pi / 2, -np.pi / 2):
            dirs = self.bundle.directions(np.array([azimuth])) @ r_wb.T
            sides.append(to_uint(echo_profiles(self.rays, origin, dirs, self.bundle.weight, self.bundle.spacing,
                                               self.range, self.samples, cfg, rng, texture=self._texture)[0],
                                 np.uint16))
        return sides[0], sides[1]
