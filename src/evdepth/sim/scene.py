"""Scene geometry of the synthetic world and vectorised ray casting against it.

The scene is a room (axis-aligned box [0, L] x [0, W] x [0, H], seen from inside) containing boxes
standing on the floor (rotated about the vertical) and vertical cylinders (poles) from the floor up to
their top (the ceiling unless given). Every surface has an id and an affine map from world points to
texture coordinates (level-0 texels), so the texture is attached to the geometry, and a texture
contrast: 1, or 0 for an untextured surface (the sky of a street), which shows its albedo only.

Layouts (which obstacles, where): ``room`` and ``forest`` place boxes and poles anywhere in the room
(here), ``flight`` (:mod:`evdepth.sim.flight_arena`) and ``street`` (:mod:`evdepth.sim.street`) around the
camera path. Every layout keeps its obstacles ``obstacle_clearance`` away from the path.

Surface ids: room faces 0..5 (2 * axis + side, side 1 = the face at the maximum of the axis), then six
faces per box in the same order in box coordinates, then one id per pole.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from evdepth.sim import flight_arena, street
from evdepth.sim.camera import RayGrid
from evdepth.sim.config import SimConfig
from evdepth.sim.placement import Box, Obstacles, Pole, distance_to_box, place, yaw_matrix

# Rays are only cast against an obstacle inside the image rectangle its bounding box projects to, the box
# clipped to the part at least this far [m] in front of the camera plane.
_NEAR = 1e-3
# The room face that is the ceiling (2 * axis z + side max): the sky of street layouts.
CEILING = 5

# The box distance under its earlier name (tests of the room and forest layouts import it from here).
_distance_to_box = distance_to_box


@dataclass
class Scene:
    """Geometry and surface attributes (float64 world metres unless noted)."""

    room: np.ndarray  # (3,) room extent along x, y, z
    box_centre: np.ndarray  # (nb, 3)
    box_half: np.ndarray  # (nb, 3) half extents in box coordinates
    box_yaw: np.ndarray  # (nb,) rad, rotation about world z
    pole_centre: np.ndarray  # (np, 2) x, y
    pole_radius: np.ndarray  # (np,)
    # (n_surfaces, 13) float32 per surface: s = a . (x, y, z) + a0 (columns 0-3), t likewise (4-7),
    # unit normal (8-10; unused for poles), albedo (11), texture contrast (12: 1, or 0 untextured).
    surface_table: np.ndarray
    pole_map: np.ndarray  # (np, 4) float64: (angle origin [rad], radius / texel, s offset, t offset)
    texel: float  # m, level-0 texel size
    n_placement_failures: int = 0
    # (np,) z of each pole's top [m], or None: every pole reaches the ceiling. A pole's top is only seen
    # correctly from below it (its top disc is not modelled); SimConfig keeps street cameras below.
    pole_top: np.ndarray | None = None

    def __post_init__(self) -> None:
        self.pole_tops = np.full(self.n_poles, self.room[2]) if self.pole_top is None else self.pole_top
        self.corners = self._bounding_corners()
        # Contiguous columns of the surface table: per-pixel lookups with take() are fastest on these.
        self.surface_columns = [np.ascontiguousarray(c) for c in self.surface_table.T]

    @property
    def n_boxes(self) -> int:
        return int(self.box_centre.shape[0])

    @property
    def n_poles(self) -> int:
        return int(self.pole_centre.shape[0])

    @property
    def first_pole_id(self) -> int:
        return 6 + 6 * self.n_boxes

    def obstacles(self) -> list[Box | Pole]:
        """Every obstacle (boxes, then poles) as a :class:`Box` or :class:`Pole`."""
        boxes = [
            Box(centre, half, float(yaw))
            for centre, half, yaw in zip(self.box_centre, self.box_half, self.box_yaw, strict=True)
        ]
        poles = [
            Pole(xy, float(r), float(top))
            for xy, r, top in zip(self.pole_centre, self.pole_radius, self.pole_tops, strict=True)
        ]
        return boxes + poles

    def _bounding_corners(self) -> np.ndarray:
        """(n_obstacles, 8, 3) world corners of every obstacle's bounding box (boxes, then poles)."""
        boxes = [
            c + (_CORNER_SIGNS * h) @ yaw_matrix(yaw).T
            for c, h, yaw in zip(self.box_centre, self.box_half, self.box_yaw, strict=True)
        ]
        poles = [
            np.array([cx, cy, top / 2]) + _CORNER_SIGNS * np.array([r, r, top / 2])
            for (cx, cy), r, top in zip(self.pole_centre, self.pole_radius, self.pole_tops, strict=True)
        ]
        return np.array(boxes + poles, dtype=float).reshape(-1, 8, 3)


_CORNER_SIGNS = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=float)
# The 12 edges of a bounding box as pairs of corner indices (corner 4 ix + 2 iy + iz of _CORNER_SIGNS).
_EDGES = np.array([(a, a | bit) for a in range(8) for bit in (1, 2, 4) if not a & bit])


def _surface_map(rng: np.random.Generator, cfg: SimConfig, axes_world: np.ndarray, origin: np.ndarray):
    """(2, 4) affine map of world points to texel coordinates for a plane spanned by ``axes_world`` (2, 3).

    The texture is rotated in-plane by a random angle (if enabled) and shifted by a random offset, so that
    surfaces sharing one tileable texture look different.
    """
    angle = rng.uniform(0, 2 * np.pi) if cfg.texture_rotation else 0.0
    c, s = np.cos(angle), np.sin(angle)
    in_plane = np.array([[c, -s], [s, c]]) @ axes_world / cfg.texel  # (2, 3)
    offset = rng.uniform(0, cfg.texture_size, size=2)
    out = np.zeros((2, 4))
    out[:, :3] = in_plane
    out[:, 3] = offset - in_plane @ origin
    return out


def _room_obstacles(cfg: SimConfig, path: np.ndarray, rng: np.random.Generator) -> Obstacles:
    """Room and forest layouts: boxes (room only) and floor-to-ceiling poles anywhere in the room, clear of
    the path; an obstacle that finds no place in ``placement_attempts`` draws is left out (counted)."""
    room = np.array([cfg.room_length, cfg.room_width, cfg.room_height])
    n_boxes = cfg.n_boxes if cfg.layout == "room" else 0
    n_poles = cfg.n_poles if cfg.layout == "room" else cfg.forest_poles

    def draw_box() -> Box:
        half = 0.5 * np.array(
            [
                rng.uniform(cfg.box_size_min, cfg.box_size_max),
                rng.uniform(cfg.box_size_min, cfg.box_size_max),
                rng.uniform(cfg.box_height_min, min(cfg.box_height_max, room[2])),
            ]
        )
        yaw = rng.uniform(0, np.pi / 2)
        reach = np.hypot(half[0], half[1])
        xy = rng.uniform(np.minimum(reach, room[:2] / 2), np.maximum(room[:2] - reach, room[:2] / 2))
        return Box(np.array([xy[0], xy[1], half[2]]), half, yaw)

    def draw_pole() -> Pole:
        r = rng.uniform(cfg.pole_radius_min, cfg.pole_radius_max)
        return Pole(rng.uniform(r, room[:2] - r), r, room[2])

    def clear(obstacle: Box | Pole, _kept: list) -> bool:
        if isinstance(obstacle, Box):
            gap = distance_to_box(path, obstacle.centre, obstacle.half, obstacle.yaw).min()
        else:  # floor to ceiling: the horizontal distance to the axis, less the radius
            gap = np.hypot(*(path[:, :2] - obstacle.xy).T).min() - obstacle.radius
        return gap >= cfg.obstacle_clearance

    boxes, box_failures = place(n_boxes, cfg.placement_attempts, draw_box, clear)
    poles, pole_failures = place(n_poles, cfg.placement_attempts, draw_pole, clear)
    return Obstacles(boxes, poles, box_failures + pole_failures)


def build_scene(
    cfg: SimConfig, path: np.ndarray, rng: np.random.Generator, obstacle_gap: float = 0.0
) -> Scene:
    """Random scene of the configured layout whose obstacles keep clear of the camera path.

    Args:
        path: (M, 3) world positions the camera visits (dense samples of its trajectory).
        obstacle_gap: flight layouts: the least gap [m] between obstacles and to the walls
            (:func:`evdepth.sim.flight_arena.flight_obstacles`).
    """
    room = np.array([cfg.room_length, cfg.room_width, cfg.room_height])
    if cfg.layout == "flight":
        obstacles = flight_arena.flight_obstacles(cfg, path, rng, obstacle_gap)
    elif cfg.layout == "street":
        obstacles = street.street_obstacles(cfg, path, rng)
    else:
        obstacles = _room_obstacles(cfg, path, rng)
    boxes, poles = obstacles.boxes, obstacles.poles

    maps, normals = [], []
    eye = np.eye(3)
    for axis in range(3):
        others = [a for a in range(3) if a != axis]
        for _side in range(2):
            maps.append(_surface_map(rng, cfg, eye[others], np.zeros(3)))
            normals.append(eye[axis])
    for box in boxes:
        rot = yaw_matrix(box.yaw)
        for axis in range(3):
            others = [a for a in range(3) if a != axis]
            for _side in range(2):
                maps.append(_surface_map(rng, cfg, rot[:, others].T, box.centre))
                normals.append(rot[:, axis])
    pole_map = np.array(
        [
            [
                rng.uniform(0, 2 * np.pi),
                pole.radius / cfg.texel,
                rng.uniform(0, cfg.texture_size),
                rng.uniform(0, cfg.texture_size),
            ]
            for pole in poles
        ]
    ).reshape(-1, 4)
    n_surfaces = len(maps) + len(poles)
    table = np.zeros((n_surfaces, 13))
    table[: len(maps), 0:4] = np.array(maps)[:, 0]
    table[: len(maps), 4:8] = np.array(maps)[:, 1]
    table[: len(maps), 8:11] = np.array(normals)
    table[:, 11] = rng.uniform(cfg.albedo_min, cfg.albedo_max, size=n_surfaces)
    table[:, 12] = 1.0
    untextured = [CEILING] if cfg.layout == "street" else []
    table[untextured, 11] = cfg.albedo_max  # an untextured sky is as bright as the brightest surface
    table[untextured, 12] = 0.0
    tops = np.array([pole.top for pole in poles])
    return Scene(
        room=room,
        box_centre=np.array([box.centre for box in boxes]).reshape(-1, 3),
        box_half=np.array([box.half for box in boxes]).reshape(-1, 3),
        box_yaw=np.array([box.yaw for box in boxes]),
        pole_centre=np.array([pole.xy for pole in poles]).reshape(-1, 2),
        pole_radius=np.array([pole.radius for pole in poles]),
        surface_table=table.astype(np.float32),
        pole_map=pole_map,
        texel=cfg.texel,
        n_placement_failures=obstacles.n_failures,
        pole_top=None if np.all(tops >= room[2]) else tops,
    )


@dataclass
class Hit:
    """Result of casting the rays of a grid (rows, cols) from one camera pose.

    ``depth`` float32 z-depth in the camera frame [m] (the ray parameter, since rays are (X, Y, 1)),
    ``surface`` int64 surface id, ``dx, dy, dz`` float32 world ray directions.
    """

    depth: np.ndarray
    surface: np.ndarray
    dx: np.ndarray
    dy: np.ndarray
    dz: np.ndarray


def _screen_rectangles(scene: Scene, rotation: np.ndarray, origin: np.ndarray, grid: RayGrid) -> list:
    """Per obstacle, the (r0, r1, c0, c1) grid slice its bounding box can cover, or None if not visible.

    A bounding box crossing the plane z = _NEAR (e.g. a building beside the camera) is clipped to its part
    in front: the slice bounds the projections of its corners in front and of the points where its edges
    cross that plane.
    """
    n = scene.corners.shape[0]
    if n == 0:
        return []
    cam = (scene.corners - origin) @ rotation  # (n, 8, 3) camera-frame corners
    z = cam[..., 2]
    start, end = cam[:, _EDGES[:, 0]], cam[:, _EDGES[:, 1]]  # (n, 12, 3) edge end points
    crossing = (start[..., 2] > _NEAR) != (end[..., 2] > _NEAR)
    length_z = np.where(crossing, end[..., 2] - start[..., 2], 1.0)
    cut = start + (np.where(crossing, _NEAR - start[..., 2], 0.0) / length_z)[..., None] * (end - start)
    points = np.concatenate([cam, cut], axis=1)  # (n, 20, 3)
    valid = np.concatenate([z > _NEAR, crossing], axis=1)
    zs = np.where(valid, points[..., 2], 1.0)
    X, Y = points[..., 0] / zs, points[..., 1] / zs
    rows, cols = grid.shape
    c0 = np.maximum(np.searchsorted(grid.X, np.where(valid, X, np.inf).min(1)) - 1, 0)
    c1 = np.minimum(np.searchsorted(grid.X, np.where(valid, X, -np.inf).max(1)) + 1, cols)
    r0 = np.maximum(np.searchsorted(grid.Y, np.where(valid, Y, np.inf).min(1)) - 1, 0)
    r1 = np.minimum(np.searchsorted(grid.Y, np.where(valid, Y, -np.inf).max(1)) + 1, rows)
    seen = valid.any(1) & (r1 > r0) & (c1 > c0)
    return [(int(r0[i]), int(r1[i]), int(c0[i]), int(c1[i])) if seen[i] else None for i in range(n)]


def cast_rays(scene: Scene, rotation: np.ndarray, origin: np.ndarray, grid: RayGrid) -> Hit:
    """Nearest surface along every ray of ``grid`` seen from world-from-camera ``rotation`` and ``origin``."""
    with np.errstate(divide="ignore", invalid="ignore"):
        return cast_rays_unchecked(scene, rotation, origin, grid)


def cast_rays_unchecked(scene: Scene, rotation: np.ndarray, origin: np.ndarray, grid: RayGrid) -> Hit:
    """:func:`cast_rays` without silencing floating-point warnings: rays parallel to a plane divide by
    zero (giving harmless infinities). Hot loops call this inside one ``np.errstate`` block."""
    R = rotation.astype(np.float32)
    X, Y = grid.X[None, :], grid.Y[:, None]
    # World direction of ray (X, Y, 1); the constant goes into the small row vector first.
    dx = (R[0, 0] * X + R[0, 2]) + R[0, 1] * Y
    dy = (R[1, 0] * X + R[1, 2]) + R[1, 1] * Y
    dz = (R[2, 0] * X + R[2, 2]) + R[2, 1] * Y
    o = origin.astype(np.float32)
    # Room seen from inside: along each axis the exit plane is the maximum face if the ray goes up.
    # copysign keeps the sign of a zero direction, so such rays get +inf (never -inf).
    half = (scene.room / 2).astype(np.float32)
    tx = (np.copysign(half[0], dx) + (half[0] - o[0])) / dx
    ty = (np.copysign(half[1], dy) + (half[1] - o[1])) / dy
    tz = (np.copysign(half[2], dz) + (half[2] - o[2])) / dz
    depth = np.minimum(np.minimum(tx, ty), tz)
    # Surface id 2 * axis + (ray runs up the axis), by boolean arithmetic (no data-dependent branches).
    is_x = tx == depth
    is_y = (ty == depth) & ~is_x
    is_z = ~(is_x | is_y)
    up = (is_x & (dx > 0)) | (is_y & (dy > 0)) | (is_z & (dz > 0))
    surface = 2 * is_y.astype(np.intp) + 4 * is_z + up
    rects = _screen_rectangles(scene, rotation, origin, grid)
    for b in range(scene.n_boxes):
        if rects[b] is not None:
            _cast_box(scene, b, o, dx, dy, dz, depth, surface, rects[b])
    for p in range(scene.n_poles):
        rect = rects[scene.n_boxes + p]
        if rect is not None:
            _cast_pole(scene, p, o, dx, dy, dz, depth, surface, rect)
    return Hit(depth, surface, dx, dy, dz)


def _cast_box(scene: Scene, b: int, o, dx, dy, dz, depth, surface, rect) -> None:
    r0, r1, c0, c1 = rect
    sl = (slice(r0, r1), slice(c0, c1))
    c, s = np.cos(scene.box_yaw[b]), np.sin(scene.box_yaw[b])
    rel = o - scene.box_centre[b].astype(np.float32)
    # Ray in box coordinates (box rotated by yaw about z).
    ox, oy, oz = c * rel[0] + s * rel[1], -s * rel[0] + c * rel[1], rel[2]
    ddx, ddy, ddz = dx[sl], dy[sl], dz[sl]
    lx = np.float32(c) * ddx + np.float32(s) * ddy
    ly = np.float32(-s) * ddx + np.float32(c) * ddy
    hx, hy, hz = scene.box_half[b]
    entries, exits = [], []
    for origin_a, d_a, h_a in ((ox, lx, hx), (oy, ly, hy), (oz, ddz, hz)):
        inv = np.float32(1.0) / d_a
        t1 = np.float32(-h_a - origin_a) * inv
        t2 = np.float32(h_a - origin_a) * inv
        entries.append(np.minimum(t1, t2))
        exits.append(np.maximum(t1, t2))
    t_in = np.maximum(np.maximum(entries[0], entries[1]), entries[2])
    t_out = np.minimum(np.minimum(exits[0], exits[1]), exits[2])
    hit = (t_in <= t_out) & (t_in > 0) & (t_in < depth[sl])
    if not hit.any():
        return
    is_x = entries[0] == t_in
    is_y = ~is_x & (entries[1] == t_in)
    axis = np.where(is_x, 0, np.where(is_y, 1, 2))
    # Entering through the face at -h when the ray runs up the axis, at +h (side 1) otherwise.
    going_down = np.where(is_x, lx < 0, np.where(is_y, ly < 0, ddz < 0))
    face = 6 + 6 * b + 2 * axis + going_down
    np.copyto(depth[sl], t_in, where=hit)
    np.copyto(surface[sl], face, where=hit)


def _cast_pole(scene: Scene, p: int, o, dx, dy, dz, depth, surface, rect) -> None:
    r0, r1, c0, c1 = rect
    sl = (slice(r0, r1), slice(c0, c1))
    cx, cy = scene.pole_centre[p]
    r = scene.pole_radius[p]
    ox, oy = np.float32(o[0] - cx), np.float32(o[1] - cy)
    ddx, ddy = dx[sl], dy[sl]
    a = ddx * ddx + ddy * ddy
    half_b = ox * ddx + oy * ddy
    cc = np.float32(ox * ox + oy * oy - r * r)  # > 0: the camera is outside every pole
    disc = half_b * half_b - a * cc
    t = (-half_b - np.sqrt(np.maximum(disc, 0))) / a
    hit = (disc >= 0) & (t > 0) & (t < depth[sl])
    top = scene.pole_tops[p]
    if top < scene.room[2]:
        # Seen from below its top, a ray whose entry point lies above the top misses the pole.
        hit &= o[2] + t * dz[sl] <= np.float32(top)
    if not hit.any():
        return
    np.copyto(depth[sl], t, where=hit)
    np.copyto(surface[sl], scene.first_pole_id + p, where=hit)


def surface_coordinates(scene: Scene, hit: Hit, origin: np.ndarray, focal: float, grid: RayGrid):
    """Texture coordinates and footprint of every hit.

    Returns (all float32, shaped like the grid):
        s, t: level-0 texel coordinates of the hit point on its surface;
        footprint: width [m] of the sample's footprint across the ray at the hit (the caller divides by
            the clamped |cos(incidence)| to get its major axis on the surface);
        cos_incidence: |cos| of the angle between ray and surface normal;
        albedo: albedo of the hit surface;
        contrast: texture contrast of the hit surface (1, or 0 where untextured).
    """
    t = hit.depth
    o = origin.astype(np.float32)
    px = o[0] + t * hit.dx
    py = o[1] + t * hit.dy
    pz = o[2] + t * hit.dz
    sid = hit.surface
    col = scene.surface_columns
    s = col[0].take(sid) * px + col[1].take(sid) * py + col[2].take(sid) * pz + col[3].take(sid)
    tt = col[4].take(sid) * px + col[5].take(sid) * py + col[6].take(sid) * pz + col[7].take(sid)
    ray_norm = grid.norm
    cos = np.abs(col[8].take(sid) * hit.dx + col[9].take(sid) * hit.dy + col[10].take(sid) * hit.dz)
    if scene.n_poles:
        on_pole = np.flatnonzero(hit.surface.ravel() >= scene.first_pole_id)
        if on_pole.size:
            k = hit.surface.ravel()[on_pole] - scene.first_pole_id
            qx = px.ravel()[on_pole] - scene.pole_centre[k, 0]
            qy = py.ravel()[on_pole] - scene.pole_centre[k, 1]
            pm = scene.pole_map[k]
            # Angle from a random origin, wrapped to [-pi, pi) and mirrored, so the texture has no seam.
            angle = np.abs(np.mod(np.arctan2(qy, qx) - pm[:, 0] + np.pi, 2 * np.pi) - np.pi)
            s.ravel()[on_pole] = angle * pm[:, 1] + pm[:, 2]
            tt.ravel()[on_pole] = pz.ravel()[on_pole] / scene.texel + pm[:, 3]
            dxs, dys = hit.dx.ravel()[on_pole], hit.dy.ravel()[on_pole]
            cos.ravel()[on_pole] = np.abs(qx * dxs + qy * dys) / scene.pole_radius[k]
    cos /= ray_norm
    # A pixel (1 / supersample of it per sample) subtends ray_norm / focal per unit of ray parameter.
    footprint = t * ray_norm * np.float32(1.0 / (focal * grid.supersample))
    return s, tt, footprint, cos, col[11].take(sid), col[12].take(sid)
