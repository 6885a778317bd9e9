# The default dataset: the built-in synthetic event world (evdepth.sim), room with noise textures.
# Read by the evdepth-data app; `sim:` holds every evdepth.sim.config.SimConfig field (units in comments).
kind: synthetic
name: synthetic_room_noise
height: 128
width: 160
bin_duration: 0.02     # s
bin_cap: null          # max events per bin (null = no cap)
min_events_per_bin: 10
sequence_duration: 2.0 # s
splits: {train: 200, val: 10, test: 10}   # number of sequences per split
seed: 0
sim:
  scene: room_noise  # one of SCENE_FAMILIES: "<layout>_<texture>"
  room_length: 8.0  # m, extent along world x
  room_width: 6.0  # m, extent along world y
  room_height: 3.0  # m, extent along world z
  n_boxes: 4  # textured boxes standing on the floor (room and flight layouts)
  box_size_min: 0.4  # m, horizontal edge length range of a box
  box_size_max: 1.2
  box_height_min: 0.4  # m, height range of a box
  box_height_max: 1.8
  n_poles: 3  # floor-to-ceiling vertical cylinders (room and flight layouts)
  forest_poles: 24  # poles in forest layouts (which have no boxes)
  pole_radius_min: 0.06  # m
  pole_radius_max: 0.25  # m
  obstacle_clearance: 0.6  # m, minimum distance between the camera path and any obstacle
  wall_margin: 0.6  # m, minimum distance between the camera path and walls, floor, ceiling
  placement_attempts: 200  # random tries per obstacle before it is left out (reported in attrs)
  max_unplaced_fraction: 0.5  # flight, street: leaving out more of a kind's obstacles is an error
  flight_panels: 4  # free-standing panels (thin boxes standing on the floor, random yaw)
  panel_width_min: 0.8  # m, horizontal extent range of a panel
  panel_width_max: 2.0
  panel_height_min: 1.0  # m, height range of a panel
  panel_height_max: 2.5
  panel_thickness: 0.05  # m
  obstacle_distance_max: 8.0  # m, the farthest an obstacle may be from the camera path
  street_width: 18.0  # m, building line to building line across the street
  sidewalk_width: 3.0  # m, building line to curb
  lane_offset: -1.75  # m, camera lane centre from the street axis (< 0: right of travel)
  building_length_min: 8.0  # m, extent along the street
  building_length_max: 30.0
  building_height_min: 6.0  # m
  building_height_max: 20.0
  building_gap_max: 6.0  # m, gap between neighbouring buildings, uniform in [0, max]
  building_setback_max: 2.0  # m, facade behind the building line, uniform in [0, max]
  street_cars: 16  # cars parked against both curbs (boxes aligned with the street)
  car_length: 4.5  # m
  car_width: 1.8  # m
  car_height: 1.5  # m
  car_gap_min: 1.0  # m, bumper to bumper, at least, between cars parked on one side
  street_poles: 20  # lamp posts and tree trunks along the middle of both sidewalks
  street_pole_height_min: 3.0  # m, height range of a street pole (above the camera)
  street_pole_height_max: 8.0
  texel: 0.01  # m, size of one texel of the finest mip level
  texture_size: 1024  # texels per side of the tileable texture (power of two)
  log_contrast: 1.2  # log-intensity range of a texture: I = albedo exp(-log_contrast (1 - texture))
  albedo_min: 0.35  # per-surface albedo range (surfaces differ in brightness)
  albedo_max: 1.0
  texture_rotation: true  # random in-plane rotation of the texture on every surface
  noise_beta: 2.0  # amplitude spectrum slope of the fractal noise, |k|^-beta
  noise_min_wavelength: 0.06  # m, finest noise detail
  noise_max_wavelength: 2.0  # m, coarsest noise detail
  checker_size: 0.2  # m, checker square side (rounded so that the texture tiles)
  stripe_period: 0.25  # m, period of the stripes (rounded so that the texture tiles)
  blob_density: 2.5  # blobs per square metre of surface
  blob_radius_min: 0.04  # m
  blob_radius_max: 0.25  # m
  edge_width: 0.03  # m, width of the (box-filtered) edges of checkers, stripes and blobs
  mip_bias: 0.5  # log2 offset of the mip level: > 0 blurs more and keeps ESIM from aliasing
  min_cos_incidence: 0.25  # clamp of |cos| of the viewing angle in the texture footprint
  supersample: 1  # s x s rays per pixel, averaged in linear intensity
  renderer: numpy  # numpy (vectorised reference) or compiled (C++, built on first use; needs a C++ compiler)
  fov_deg: 90.0  # horizontal field of view; fx = fy = (W / 2) / tan(fov / 2)
  motion: random6dof  # one of MOTIONS
  linear_speed: 1.5  # m/s, RMS camera speed of random6dof motion
  angular_speed: 1.2  # rad/s, RMS angular speed of random6dof motion
  motion_components: 3  # sinusoids per degree of freedom (random6dof, forward)
  motion_freq_min: 0.15  # Hz, frequency range of those sinusoids (forward: lateral path, wobble)
  motion_freq_max: 0.6  # Hz
  max_pitch_deg: 20.0  # bound on |pitch| (random6dof)
  max_roll_deg: 15.0  # bound on |roll| (random6dof)
  drone_speed: 2.0  # m/s, mean forward speed along the closed flight loop
  drone_height: 1.2  # m above the floor, constant
  drone_pitch_deg: 0.0  # camera tilt, positive looks down
  drone_wobble: 0.2  # relative amplitude of the loop's harmonics (0 = ellipse), < 0.35
  drone_bank_gain: 1.0  # roll = gain * coordinated-turn bank angle (0 = level camera)
  forward_speed_min: 0.5  # m/s, along-track speed range of forward motion, drawn per sequence
  forward_speed_max: 3.0
  forward_height: 1.3  # m above the floor, constant (forward)
  forward_yaw_rate_max: 0.5  # rad/s, bound on |yaw rate| (forward)
  forward_lateral_max: 1.5  # m, bound on the sideways excursion from a straight line (forward)
  forward_pitch_deg: 0.0  # camera tilt, positive looks down (forward)
  forward_bank_gain: 1.0  # roll = gain * coordinated-turn bank angle (forward)
  forward_wobble_deg: 0.5  # bound on extra pitch and on extra roll oscillations (forward)
  contrast_pos: 0.2  # mean positive log-intensity threshold C+
  contrast_neg: 0.2  # mean negative log-intensity threshold C-
  contrast_sigma: 0.03  # per-pixel Gaussian spread of both thresholds
  contrast_min: 0.05  # floor of any pixel's threshold
  refractory: 0.0001  # s, per pixel: a crossing sooner than this after the last event is suppressed
  log_eps: 0.001  # log intensity = log(I + log_eps), I in [0, 1]
  noise_rate: 0.0  # Hz per pixel, uniform background-activity events (either polarity)
  max_px_step: 0.5  # px, the most any scene point may move on the image between renders
  max_log_step: 0.5  # the most a pixel's log intensity may change between renders, in thresholds
  min_time_step: 1.0e-6  # s, adaptive step floor (steps there are accepted and counted)
  max_time_step: 0.005  # s, adaptive step ceiling
