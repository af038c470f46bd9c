"""Configuration of the dive simulator (`auvpost simulate`). Lengths m, angles deg, times s, rates Hz."""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum

from auvpost.errors import check_options
from auvpost.io.writer import LogFormat


class SceneKind(StrEnum):
    MANIFOLD = "manifold"  # a subsea manifold several metres across on a gently sloping seabed
    FLAT = "flat"  # a low object lying on the seabed
    BREAKWATER = "breakwater"  # three 12 × 12 × 8 m blocks, as in the paper's simulation
    TANK = "tank"  # a 10 × 8 × 4 m test tank with objects on its floor, a scanning sonar head on a fixed mount


class SonarMessage(StrEnum):
    DETECTIONS = "detections"  # marine_acoustic_msgs/SonarDetections
    LASERSCAN = "laserscan"  # sensor_msgs/LaserScan
    POINTCLOUD2 = "pointcloud2"  # sensor_msgs/PointCloud2


@dataclass
class MbesConfig:
    beams: int = 256
    swath_deg: float = 120.0  # full fan, ±60°
    rate: float = 10.0
    max_range: float = 60.0
    range_noise: float = 0.02  # σ, m, plus range_noise_rel · range
    range_noise_rel: float = 0.001
    dropout: float = 0.02  # share of beams with no detection
    flagged: float = 0.01  # share of beams flagged bad (their range is an outlier)
    message: SonarMessage = SonarMessage.DETECTIONS
    mount_xyz: list[float] = field(default_factory=lambda: [0.6, 0.0, -0.35])  # in base_link

    def __post_init__(self) -> None:
        check_options(self, positive=("beams", "swath_deg", "rate", "max_range"),
                      non_negative=("range_noise", "range_noise_rel", "dropout", "flagged"))


class CameraRig(StrEnum):
    """The cameras of the photo passes: a calibrated stereo pair, or one camera (most ROVs and many AUVs)."""

    STEREO = "stereo"
    MONO = "mono"


class ScanMessage(StrEnum):
    """How the scanning sonar's driver logs a scan line (one point per range bin along the beam)."""

    POINTCLOUD2 = "pointcloud2"  # sensor_msgs/PointCloud2 with an intensity field
    POINTCLOUD = "pointcloud"  # sensor_msgs/PointCloud with an intensity channel
    CUSTOM = "custom"  # the driver's own message (sim.sonar.SCAN_LINE_TYPE), its definition in the log


@dataclass
class EchoConfig:
    """What an imaging or scanning sonar's bins hold besides the geometry (intensities after the driver's TVG)."""

    echo_level: float = 150.0  # a surface at normal incidence filling the beam
    noise: float = 3.0  # Rayleigh σ of the noise floor
    ringdown: float = 220.0  # intensity at the head, decaying over ringdown_length
    ringdown_length: float = 0.12  # m
    multipath: float = 0.3  # amplitude of the echo again at twice a return's range (head → target → head → target)

    def __post_init__(self) -> None:
        check_options(self, positive=("echo_level", "ringdown_length"), non_negative=("noise", "ringdown", "multipath"))


@dataclass
class ScanningSonarConfig(EchoConfig):
    """A mechanical scanning sonar head (a 1 MHz profiling head of the Imagenex 881A / Tritech SeaKing class)."""

    steps_per_turn: int = 400  # head steps per revolution (one gradian each)
    turns: float = 2.0
    rate: float = 20.0  # scan lines per second
    range: float = 10.0  # m: the far edge of the last bin
    bins: int = 200
    horizontal_beamwidth_deg: float = 1.0  # −3 dB, full width
    vertical_aperture_deg: float = 20.0  # full width
    message: ScanMessage = ScanMessage.POINTCLOUD2
    mount_xyz: list[float] = field(default_factory=lambda: [0.4, -0.3, -2.0])  # head in the tank frame
    mount_yaw_deg: float = 15.0  # head's x axis from the tank's x axis

    def __post_init__(self) -> None:
        super().__post_init__()
        check_options(self, positive=("steps_per_turn", "turns", "rate", "range", "bins", "horizontal_beamwidth_deg",
                                      "vertical_aperture_deg"))


@dataclass
class ImagingSonarConfig(EchoConfig):
    """A forward-looking imaging sonar (an Oculus M750d / Gemini 720is class multibeam imager), tilted down, logged
    as marine_acoustic_msgs/ProjectedSonarImage on /fls/image; off unless enabled."""

    enabled: bool = False
    beams: int = 96
    fov_deg: float = 130.0  # horizontal field of view
    beamwidth_deg: float = 1.0  # −3 dB horizontal width of one beam
    vertical_aperture_deg: float = 20.0
    tilt_deg: float = 25.0  # boresight below the horizontal
    range: float = 30.0  # m: the far edge of the last bin
    bins: int = 300
    rate: float = 3.0  # pings per second
    multipath: float = 0.0  # over an open seabed the second echo falls past the range
    echo_level: float = 6000.0  # the gain an operator sets to see the seabed (structures facing the head saturate)
    mount_xyz: list[float] = field(default_factory=lambda: [0.95, 0.0, -0.15])  # in base_link

    def __post_init__(self) -> None:
        super().__post_init__()
        check_options(self, positive=("beams", "fov_deg", "beamwidth_deg", "vertical_aperture_deg", "range", "bins", "rate"))


@dataclass
class SidescanSimConfig(EchoConfig):
    """A side-scan sonar on the survey legs (a 600 kHz payload of the Sea Scan / EdgeTech class), logged as XTF
    (DIR/sidescan.xtf) with the vehicle's fixes in lon / lat, and as its driver's message in the dive log
    (/sidescan/ping); off unless enabled."""

    enabled: bool = False
    frequency_khz: float = 600.0
    range: float | None = None  # m of slant range per side; None: 6 × the survey altitude (side-scan surveys fly
    #                             at 10–20 % of their range)
    sample_size: float = 0.03  # m of slant range per sample (a 600 kHz pulse resolves about 1.5 cm)
    rate: float = 8.0  # pings per second
    beamwidth_deg: float = 0.5  # along track, −3 dB
    vertical_aperture_deg: float = 80.0
    tilt_deg: float = 45.0  # the beams' axis below the horizontal
    rays: int = 400  # across the vertical aperture, per side
    echo_level: float = 2.0e6  # 16-bit samples: the seabed at the far range about 15 dB over the noise, as a survey
    #                            side-scan's is (shadows there are dark)
    noise: float = 40.0
    ringdown: float = 0.0
    multipath: float = 0.0
    mount_xyz: list[float] = field(default_factory=lambda: [0.2, 0.0, -0.25])  # in base_link

    def __post_init__(self) -> None:
        super().__post_init__()
        check_options(self, positive=("frequency_khz", "range", "sample_size", "rate", "beamwidth_deg",
                                      "vertical_aperture_deg", "rays"))


@dataclass
class ScannerSimConfig:
    """A 3D laser scanner (a Voyis Insight / 2G Robotics ULS class): its line swept across a window while the
    vehicle holds station at each view of the scan mission it flies (sim.mission); one sweep is one
    sensor_msgs/PointCloud2 (x, y, z, intensity, time) on /scanner/points, in its own frame `scanner`."""

    hfov_deg: float = 90.0  # the sweep's window, as plan scan's sensors.scanner_hfov_deg / _vfov_deg assume
    vfov_deg: float = 60.0
    columns: int = 300  # line positions across the window (0.3°)
    rows: int = 200  # points along the line (0.3°)
    sweep_time: float = 4.0  # s per sweep
    range: float = 20.0  # m, in clear water (plan scan's sensors.scanner_range)
    range_noise: float = 0.003  # σ, m, plus range_noise_rel · range (laser triangulation: mm at 1 m, ~1 cm at 10 m)
    range_noise_rel: float = 0.001
    dropout: float = 0.02  # share of points with no return (dark or glancing surfaces)
    hold: float = 2.0  # s the vehicle settles at a view before the sweep
    yaw_rate_deg: float = 15.0  # deg/s turning on the spot to the view's heading
    mount_xyz: list[float] = field(default_factory=lambda: [0.8, 0.0, -0.1])  # in base_link, axes as base_link's

    def __post_init__(self) -> None:
        check_options(self, positive=("hfov_deg", "vfov_deg", "columns", "rows", "sweep_time", "range", "yaw_rate_deg"),
                      non_negative=("range_noise", "range_noise_rel", "dropout", "hold"))


@dataclass
class CameraConfig:
    rig: CameraRig = CameraRig.STEREO  # mono: the left camera alone, on /camera/image_raw
    width: int = 640
    height: int = 480
    hfov_deg: float = 70.0
    baseline: float = 0.2  # m
    k1: float = -0.05  # radial distortion (plumb_bob)
    k2: float = 0.01
    rate: float = 2.0  # stereo pairs per second during photo passes
    tilt_deg: float = 25.0  # optical axis tilted forward from straight down
    mount_xyz: list[float] = field(default_factory=lambda: [0.9, -0.1, -0.3])  # left camera in base_link
    noise: float = 2.0  # σ of pixel noise, grey levels
    supersample: int = 3  # rays per edge pixel along each axis, averaged (anti-aliasing); 1 = one ray per pixel
    jpeg_quality: int = 92  # 0 logs raw sensor_msgs/Image
    attenuation: list[float] = field(default_factory=lambda: [0.04, 0.05, 0.14])  # β per channel B, G, R, 1/m
    backscatter: list[float] = field(default_factory=lambda: [70.0, 60.0, 20.0])  # B∞ per channel B, G, R
    strobe_power: float = 2.2

    def __post_init__(self) -> None:
        check_options(self, positive=("width", "height", "hfov_deg", "baseline", "rate", "supersample"),
                      non_negative=("noise", "jpeg_quality", "strobe_power"))


@dataclass
class NavConfig:
    rate: float = 10.0  # filtered navigation and dead-reckoning output
    dvl_noise: float = 0.01  # m/s σ per axis per sample
    dvl_bias: float = 0.004  # m/s σ of the constant velocity bias per axis
    heading_noise_deg: float = 0.03  # a fibre-optic-gyro INS
    heading_drift_deg: float = 0.005  # random-walk σ per √s
    depth_noise: float = 0.05  # m σ
    depth_rate: float = 5.0
    usbl_interval: float = 5.0  # s between acoustic fixes
    usbl_noise: float = 0.25  # m σ per horizontal axis (a mid-range USBL at 40–60 m slant range)
    imu_rate: float = 20.0

    def __post_init__(self) -> None:
        check_options(self, positive=("rate", "depth_rate", "usbl_interval", "imu_rate"),
                      non_negative=("dvl_noise", "dvl_bias", "heading_noise_deg", "heading_drift_deg", "depth_noise",
                                    "usbl_noise"))


@dataclass
class SimConfig:
    scene: SceneKind = SceneKind.MANIFOLD
    seed: int = 0
    format: LogFormat = LogFormat.MCAP
    duration: float | None = None  # s; None = the whole mission (survey then photo passes)
    speed: float = 1.2  # m/s
    turn_radius: float = 4.0  # m
    survey_altitude: float | None = None  # m; None = per scene
    photo_altitude: float = 3.0  # m above the object's top during photo passes
    survey: bool = True  # the lawnmower survey first
    photo_passes: bool = True
    mission: str | None = None  # a scan mission (`auvpost plan scan`'s mission.yaml) flown last, the scanner on
    object_position_sigma: float = 0.5  # m: a-priori database error, horizontal σ
    object_depth_sigma: float = 0.2  # m
    object_yaw_sigma_deg: float = 2.0
    extra_mesh: str | None = None  # PLY/OBJ placed as an extra object at the scene's free spot
    mbes: MbesConfig = field(default_factory=MbesConfig)
    scanning_sonar: ScanningSonarConfig = field(default_factory=ScanningSonarConfig)  # the tank scene's head
    imaging_sonar: ImagingSonarConfig = field(default_factory=ImagingSonarConfig)  # a forward-looking imager
    sidescan: SidescanSimConfig = field(default_factory=SidescanSimConfig)  # a side-scan on the survey legs
    scanner: ScannerSimConfig = field(default_factory=ScannerSimConfig)  # the 3D scanner of a scan mission
    gsf: bool = False  # also write the MBES pings as the vehicle's sonar processor would: DIR/dive.gsf
    origin_lat: float = 58.97  # deg: where the scene's local grid (x east, y north of its UTM zone) has its origin
    origin_lon: float = 5.73
    camera: CameraConfig = field(default_factory=CameraConfig)
    nav: NavConfig = field(default_factory=NavConfig)

    def __post_init__(self) -> None:
        check_options(self, positive=("duration", "speed", "turn_radius", "survey_altitude", "photo_altitude"),
                      non_negative=("object_position_sigma", "object_depth_sigma", "object_yaw_sigma_deg"))
