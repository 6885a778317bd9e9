"""Every knob of the built-in synthetic event world, with units and defaults.

World frame: x along the room's length, y along its width, z up (metres); the room is the box
[0, room_length] x [0, room_width] x [0, room_height]. Camera frame: x right, y down, z forward (OpenCV).
The room is a closed room (room layouts), the ground of a forest, a flight arena (flight layouts) or a
long street along x whose ceiling is an untextured sky (street layouts).
"""

from __future__ import annotations

from dataclasses import dataclass, fields

from evdepth.checks import check_int, check_number
from evdepth.errors import input_error

# Scene family -> (texture family, obstacle layout). Families are the *domains* of transfer experiments.
SCENE_FAMILIES: dict[str, tuple[str, str]] = {
    "room_noise": ("noise", "room"),
    "room_checker": ("checker", "room"),
    "room_stripes": ("stripes", "room"),
    "room_blobs": ("blobs", "room"),
    "forest_noise": ("noise", "forest"),
    "forest_blobs": ("blobs", "forest"),
    "flight_noise": ("noise", "flight"),
    "flight_blobs": ("blobs", "flight"),
    "flight_checker": ("checker", "flight"),
    "street_noise": ("noise", "street"),
    "street_blobs": ("blobs", "street"),
    "street_checker": ("checker", "street"),
}
MOTIONS = ("random6dof", "drone", "forward")
# Implementations of the renderer (sim/render.py): the same images within float32 rounding (design §9.3).
RENDERERS = ("numpy", "compiled")
# Layouts that place their obstacles around a forward path and need that motion.
FORWARD_LAYOUTS = ("flight", "street")

_SOURCE = "SimConfig"


@dataclass
class SimConfig:
    """Simulator configuration (validated on construction; bad values raise EvdepthInputError)."""

    # --- scene -------------------------------------------------------------------------------
    scene: str = "room_noise"  # one of SCENE_FAMILIES: "<layout>_<texture>"
    room_length: float = 8.0  # m, extent along world x
    room_width: float = 6.0  # m, extent along world y
    room_height: float = 3.0  # m, extent along world z
    n_boxes: int = 4  # textured boxes standing on the floor (room and flight layouts)
    box_size_min: float = 0.4  # m, horizontal edge length range of a box
    box_size_max: float = 1.2
    box_height_min: float = 0.4  # m, height range of a box
    box_height_max: float = 1.8
    n_poles: int = 3  # floor-to-ceiling vertical cylinders (room and flight layouts)
    forest_poles: int = 24  # poles in forest layouts (which have no boxes)
    pole_radius_min: float = 0.06  # m
    pole_radius_max: float = 0.25  # m
    obstacle_clearance: float = 0.6  # m, minimum distance between the camera path and any obstacle
    wall_margin: float = 0.6  # m, minimum distance between the camera path and walls, floor, ceiling
    placement_attempts: int = 200  # random tries per obstacle before it is left out (reported in attrs)
    max_unplaced_fraction: float = 0.5  # flight, street: leaving out more of a kind's obstacles is an error
    # --- flight arena (flight layouts): boxes, poles and panels around the forward path ------------
    flight_panels: int = 4  # free-standing panels (thin boxes standing on the floor, random yaw)
    panel_width_min: float = 0.8  # m, horizontal extent range of a panel
    panel_width_max: float = 2.0
    panel_height_min: float = 1.0  # m, height range of a panel
    panel_height_max: float = 2.5
    panel_thickness: float = 0.05  # m
    obstacle_distance_max: float = 8.0  # m, the farthest an obstacle may be from the camera path
    # --- street (street layouts): along world x, axis at y = room_width / 2, ceiling = sky --------
    street_width: float = 18.0  # m, building line to building line across the street
    sidewalk_width: float = 3.0  # m, building line to curb
    lane_offset: float = -1.75  # m, camera lane centre from the street axis (< 0: right of travel)
    building_length_min: float = 8.0  # m, extent along the street
    building_length_max: float = 30.0
    building_height_min: float = 6.0  # m
    building_height_max: float = 20.0
    building_gap_max: float = 6.0  # m, gap between neighbouring buildings, uniform in [0, max]
    building_setback_max: float = 2.0  # m, facade behind the building line, uniform in [0, max]
    street_cars: int = 16  # cars parked against both curbs (boxes aligned with the street)
    car_length: float = 4.5  # m
    car_width: float = 1.8  # m
    car_height: float = 1.5  # m
    car_gap_min: float = 1.0  # m, bumper to bumper, at least, between cars parked on one side
    street_poles: int = 20  # lamp posts and tree trunks along the middle of both sidewalks
    street_pole_height_min: float = 3.0  # m, height range of a street pole (above the camera)
    street_pole_height_max: float = 8.0
    # --- textures (defined on the surfaces in metres, so they move with the geometry) ---------
    texel: float = 0.01  # m, size of one texel of the finest mip level
    texture_size: int = 1024  # texels per side of the tileable texture (power of two)
    log_contrast: float = 1.2  # log-intensity range of a texture: I = albedo exp(-log_contrast (1 - texture))
    albedo_min: float = 0.35  # per-surface albedo range (surfaces differ in brightness)
    albedo_max: float = 1.0
    texture_rotation: bool = True  # random in-plane rotation of the texture on every surface
    noise_beta: float = 2.0  # amplitude spectrum slope of the fractal noise, |k|^-beta
    noise_min_wavelength: float = 0.06  # m, finest noise detail
    noise_max_wavelength: float = 2.0  # m, coarsest noise detail
    checker_size: float = 0.2  # m, checker square side (rounded so that the texture tiles)
    stripe_period: float = 0.25  # m, period of the stripes (rounded so that the texture tiles)
    blob_density: float = 2.5  # blobs per square metre of surface
    blob_radius_min: float = 0.04  # m
    blob_radius_max: float = 0.25  # m
    edge_width: float = 0.03  # m, width of the (box-filtered) edges of checkers, stripes and blobs
    mip_bias: float = 0.5  # log2 offset of the mip level: > 0 blurs more and keeps ESIM from aliasing
    min_cos_incidence: float = 0.25  # clamp of |cos| of the viewing angle in the texture footprint
    supersample: int = 1  # s x s rays per pixel, averaged in linear intensity
    # numpy (the vectorised reference) or compiled (sim/render_cpu.cpp, built on first use, needs a C++
    # compiler; faster, and more so with torch's intra-op threads; equal within float32 rounding; figures:
    # docs/benchmarks.md §2)
    renderer: str = "numpy"
    # --- camera and motion -------------------------------------------------------------------
    fov_deg: float = 90.0  # horizontal field of view; fx = fy = (W / 2) / tan(fov / 2)
    motion: str = "random6dof"  # one of MOTIONS
    linear_speed: float = 1.5  # m/s, RMS camera speed of random6dof motion
    angular_speed: float = 1.2  # rad/s, RMS angular speed of random6dof motion
    motion_components: int = 3  # sinusoids per degree of freedom (random6dof, forward)
    motion_freq_min: float = 0.15  # Hz, frequency range of those sinusoids (forward: lateral path, wobble)
    motion_freq_max: float = 0.6  # Hz
    max_pitch_deg: float = 20.0  # bound on |pitch| (random6dof)
    max_roll_deg: float = 15.0  # bound on |roll| (random6dof)
    drone_speed: float = 2.0  # m/s, mean forward speed along the closed flight loop
    drone_height: float = 1.2  # m above the floor, constant
    drone_pitch_deg: float = 0.0  # camera tilt, positive looks down
    drone_wobble: float = 0.2  # relative amplitude of the loop's harmonics (0 = ellipse), < 0.35
    drone_bank_gain: float = 1.0  # roll = gain * coordinated-turn bank angle (0 = level camera)
    forward_speed_min: float = 0.5  # m/s, along-track speed range of forward motion, drawn per sequence
    forward_speed_max: float = 3.0
    forward_height: float = 1.3  # m above the floor, constant (forward)
    forward_yaw_rate_max: float = 0.5  # rad/s, bound on |yaw rate| (forward)
    forward_lateral_max: float = 1.5  # m, bound on the sideways excursion from a straight line (forward)
    forward_pitch_deg: float = 0.0  # camera tilt, positive looks down (forward)
    forward_bank_gain: float = 1.0  # roll = gain * coordinated-turn bank angle (forward)
    forward_wobble_deg: float = 0.5  # bound on extra pitch and on extra roll oscillations (forward)
    # --- event generation (ESIM) -------------------------------------------------------------
    contrast_pos: float = 0.2  # mean positive log-intensity threshold C+
    contrast_neg: float = 0.2  # mean negative log-intensity threshold C-
    contrast_sigma: float = 0.03  # per-pixel Gaussian spread of both thresholds
    contrast_min: float = 0.05  # floor of any pixel's threshold
    refractory: float = 1e-4  # s, per pixel: a crossing sooner than this after the last event is suppressed
    log_eps: float = 1e-3  # log intensity = log(I + log_eps), I in [0, 1]
    noise_rate: float = 0.0  # Hz per pixel, uniform background-activity events (either polarity)
    max_px_step: float = 0.5  # px, the most any scene point may move on the image between renders
    max_log_step: float = 0.5  # the most a pixel's log intensity may change between renders, in thresholds
    min_time_step: float = 1e-6  # s, adaptive step floor (steps there are accepted and counted)
    max_time_step: float = 5e-3  # s, adaptive step ceiling

    def __post_init__(self) -> None:
        if self.scene not in SCENE_FAMILIES:
            raise input_error(_SOURCE, "scene", f"one of {sorted(SCENE_FAMILIES)}", repr(self.scene))
        if self.motion not in MOTIONS:
            raise input_error(_SOURCE, "motion", f"one of {list(MOTIONS)}", repr(self.motion))
        if self.renderer not in RENDERERS:
            raise input_error(_SOURCE, "renderer", f"one of {list(RENDERERS)}", repr(self.renderer))
        for f in fields(self):
            value = getattr(self, f.name)
            if f.type in ("float", float):
                setattr(self, f.name, check_number(_SOURCE, f.name, value))
            elif f.type in ("int", int):
                check_int(_SOURCE, f.name, value)
            elif f.type in ("bool", bool) and not isinstance(value, bool):
                raise input_error(_SOURCE, f.name, "true or false", repr(value))
        positive = (
            "room_length",
            "room_width",
            "room_height",
            "box_size_min",
            "box_height_min",
            "pole_radius_min",
            "texel",
            "noise_min_wavelength",
            "edge_width",
            "checker_size",
            "stripe_period",
            "blob_radius_min",
            "min_cos_incidence",
            "fov_deg",
            "motion_freq_min",
            "contrast_pos",
            "contrast_neg",
            "contrast_min",
            "log_eps",
            "max_px_step",
            "max_log_step",
            "min_time_step",
            "panel_width_min",
            "panel_height_min",
            "panel_thickness",
            "obstacle_distance_max",
            "street_width",
            "sidewalk_width",
            "building_length_min",
            "building_height_min",
            "car_length",
            "car_width",
            "car_height",
            "street_pole_height_min",
            "forward_speed_min",
        )
        for name in positive:
            if not getattr(self, name) > 0:
                raise input_error(_SOURCE, name, "a positive number", getattr(self, name))
        non_negative = (
            "obstacle_clearance",
            "wall_margin",
            "log_contrast",
            "noise_beta",
            "blob_density",
            "mip_bias",
            "linear_speed",
            "angular_speed",
            "max_pitch_deg",
            "max_roll_deg",
            "drone_speed",
            "drone_pitch_deg",
            "drone_wobble",
            "drone_bank_gain",
            "contrast_sigma",
            "refractory",
            "noise_rate",
            "n_boxes",
            "n_poles",
            "forest_poles",
            "max_unplaced_fraction",
            "flight_panels",
            "building_gap_max",
            "building_setback_max",
            "street_cars",
            "car_gap_min",
            "street_poles",
            "forward_yaw_rate_max",
            "forward_lateral_max",
            "forward_pitch_deg",
            "forward_bank_gain",
            "forward_wobble_deg",
        )
        for name in non_negative:
            if getattr(self, name) < 0:
                raise input_error(_SOURCE, name, "a non-negative value", getattr(self, name))
        for low, high in (
            ("box_size_min", "box_size_max"),
            ("box_height_min", "box_height_max"),
            ("pole_radius_min", "pole_radius_max"),
            ("albedo_min", "albedo_max"),
            ("noise_min_wavelength", "noise_max_wavelength"),
            ("blob_radius_min", "blob_radius_max"),
            ("motion_freq_min", "motion_freq_max"),
            ("min_time_step", "max_time_step"),
            ("panel_width_min", "panel_width_max"),
            ("panel_height_min", "panel_height_max"),
            ("building_length_min", "building_length_max"),
            ("building_height_min", "building_height_max"),
            ("street_pole_height_min", "street_pole_height_max"),
            ("forward_speed_min", "forward_speed_max"),
        ):
            if getattr(self, high) < getattr(self, low):
                raise input_error(_SOURCE, high, f">= {low} = {getattr(self, low)}", getattr(self, high))
        if not (0 < self.albedo_min and self.albedo_max <= 1):
            raise input_error(
                _SOURCE, "albedo_min", "0 < albedo_min <= albedo_max <= 1", (self.albedo_min, self.albedo_max)
            )
        if self.texture_size < 16 or self.texture_size & (self.texture_size - 1):
            raise input_error(_SOURCE, "texture_size", "a power of two >= 16", self.texture_size)
        if self.supersample < 1:
            raise input_error(_SOURCE, "supersample", "an integer >= 1", self.supersample)
        if self.motion_components < 1:
            raise input_error(_SOURCE, "motion_components", "an integer >= 1", self.motion_components)
        if self.placement_attempts < 1:
            raise input_error(_SOURCE, "placement_attempts", "an integer >= 1", self.placement_attempts)
        if not self.fov_deg < 170:
            raise input_error(_SOURCE, "fov_deg", "a field of view in (0, 170) degrees", self.fov_deg)
        if self.min_cos_incidence > 1:
            raise input_error(_SOURCE, "min_cos_incidence", "a value in (0, 1]", self.min_cos_incidence)
        if self.drone_wobble >= 0.35:
            raise input_error(_SOURCE, "drone_wobble", "a value in [0, 0.35)", self.drone_wobble)
        if self.contrast_min > min(self.contrast_pos, self.contrast_neg):
            raise input_error(_SOURCE, "contrast_min", "<= contrast_pos and contrast_neg", self.contrast_min)
        if self.max_pitch_deg >= 80 or self.max_roll_deg >= 80:
            raise input_error(
                _SOURCE,
                "max_pitch_deg",
                "pitch and roll bounds below 80 degrees",
                (self.max_pitch_deg, self.max_roll_deg),
            )
        free = min(self.room_length, self.room_width, self.room_height) - 2 * self.wall_margin
        if free <= 0:
            raise input_error(
                _SOURCE, "wall_margin", "less than half the smallest room dimension", self.wall_margin
            )
        if self.motion == "drone" and not (
            self.wall_margin <= self.drone_height <= self.room_height - self.wall_margin
        ):
            raise input_error(
                _SOURCE, "drone_height", "within wall_margin of floor and ceiling", self.drone_height
            )
        if self.max_unplaced_fraction >= 1:
            raise input_error(
                _SOURCE, "max_unplaced_fraction", "a fraction in [0, 1)", self.max_unplaced_fraction
            )
        if self.layout in FORWARD_LAYOUTS and self.motion != "forward":
            raise input_error(
                _SOURCE,
                "motion",
                f"'forward' for the {self.layout} layout of {self.scene!r}",
                repr(self.motion),
            )
        if self.motion == "forward":
            self._check_forward()
        if self.layout == "flight" and self.obstacle_distance_max <= self.obstacle_clearance:
            raise input_error(
                _SOURCE,
                "obstacle_distance_max",
                f"> obstacle_clearance = {self.obstacle_clearance}",
                self.obstacle_distance_max,
            )
        if self.layout == "street":
            self._check_street()

    def _check_forward(self) -> None:
        if not self.wall_margin <= self.forward_height <= self.room_height - self.wall_margin:
            raise input_error(
                _SOURCE, "forward_height", "within wall_margin of floor and ceiling", self.forward_height
            )
        for name in ("forward_pitch_deg", "forward_wobble_deg"):
            if getattr(self, name) >= 80:
                raise input_error(_SOURCE, name, "an angle below 80 degrees", getattr(self, name))

    def _check_street(self) -> None:
        """The street's cross-section must hold the buildings and keep the lane clear of parked cars."""
        road_half = self.street_width / 2 - self.sidewalk_width
        if road_half <= 0:
            raise input_error(
                _SOURCE,
                "sidewalk_width",
                f"< street_width / 2 = {self.street_width / 2}",
                self.sidewalk_width,
            )
        if self.street_width + 2 * self.building_setback_max >= self.room_width:
            raise input_error(
                _SOURCE,
                "room_width",
                "> street_width + 2 building_setback_max (room for the buildings)",
                self.room_width,
            )
        if self.building_height_max > self.room_height:
            raise input_error(
                _SOURCE,
                "building_height_max",
                f"<= room_height = {self.room_height} (the sky)",
                self.building_height_max,
            )
        poles_low = self.street_pole_height_min <= self.forward_height
        if poles_low or self.street_pole_height_max > self.room_height:
            raise input_error(
                _SOURCE,
                "street_pole_height_min",
                f"pole heights in (forward_height, room_height] = ({self.forward_height}, "
                f"{self.room_height}] (the camera never looks down on a pole's top)",
                (self.street_pole_height_min, self.street_pole_height_max),
            )
        free = road_half - (self.car_width if self.street_cars else 0.0)
        reach = abs(self.lane_offset) + self.forward_lateral_max + self.obstacle_clearance
        if reach > free:
            raise input_error(
                _SOURCE,
                "lane_offset",
                "a lane whose path keeps obstacle_clearance from the parked cars: |lane_offset| + "
                "forward_lateral_max + obstacle_clearance <= street_width / 2 - sidewalk_width - car_width"
                f" = {free}",
                f"{self.lane_offset} (reach {reach})",
            )

    @property
    def texture_family(self) -> str:
        return SCENE_FAMILIES[self.scene][0]

    @property
    def layout(self) -> str:
        return SCENE_FAMILIES[self.scene][1]

    @classmethod
    def from_mapping(cls, values: dict, source: str = _SOURCE) -> SimConfig:
        """Build from a plain mapping (e.g. a YAML ``sim:`` block); unknown keys are an error."""
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(values) - known)
        if unknown:
            raise input_error(
                source, unknown[0], f"one of the SimConfig fields {sorted(known)}", "unknown key"
            )
        return cls(**dict(values))
