"""Procedural single rooms: furniture layout and object placement from a seed.

:func:`make_scene` turns ``(room_type, seed)`` into a :class:`SceneSpec`,
pure data that the builder loads into pybullet. Furniture yaws are
multiples of 90 degrees, so footprints are axis-aligned rectangles; a layout
is kept only when the free floor is one connected region of the 0.25 m
navigation grid and every furniture piece can be reached.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from functools import lru_cache

import numpy as np
from scipy import ndimage
from scipy.spatial.transform import Rotation

from envs.scenes.furniture import FurnitureModel, furniture_model
from envs.scenes.objects import OBJECT_MODELS, object_parts
from envs.scenes.parts import Part

__all__ = [
    "AGENT_RADIUS",
    "GRID_STEP",
    "ROOM_TYPES",
    "FurnitureSpec",
    "ObjectSpec",
    "Placement",
    "SceneSpec",
    "WorldSurface",
    "free_floor",
    "make_scene",
    "sample_placement",
]

GRID_STEP = 0.25
AGENT_RADIUS = 0.2
WALL_HEIGHT = 2.6
MAX_ATTEMPTS = 200

# Per room type: side-length range, furniture plan (type, min, max, where),
# and the pickupable types most likely to appear there.
ROOM_PLANS: dict[str, dict] = {
    "kitchen": {
        "size": (4.0, 7.0),
        "furniture": [
            ("counter", 2, 3, "wall"),
            ("fridge", 1, 1, "wall"),
            ("cabinet", 1, 2, "wall"),
            ("drawer", 0, 1, "wall"),
            ("kitchen_island", 0, 1, "center"),
            ("dining_table", 1, 1, "center"),
            ("shelf", 0, 1, "wall"),
            ("stool", 1, 2, "center"),
            ("chair", 0, 2, "center"),
            ("microwave", 1, 1, "on_counter"),
        ],
        "objects": "mug cup bowl plate pan pot kettle bottle wine_bottle salt_shaker apple tomato "
        "potato bread egg dish_sponge spray_bottle soap_bottle credit_card key_chain cell_phone "
        "book vase",
    },
    "living_room": {
        "size": (4.5, 8.0),
        "furniture": [
            ("sofa", 1, 1, "wall"),
            ("tv_stand", 1, 1, "wall"),
            ("bookshelf", 1, 2, "wall"),
            ("coffee_table", 1, 1, "center"),
            ("armchair", 0, 2, "center"),
            ("side_table", 1, 2, "wall"),
            ("cabinet", 0, 1, "wall"),
            ("drawer", 0, 1, "wall"),
            ("safe", 0, 1, "wall"),
            ("desk", 0, 1, "wall"),
        ],
        "objects": "remote_control book laptop cell_phone credit_card key_chain watch cd vase "
        "statue candle pillow teddy_bear basketball box tissue_box alarm_clock mug bottle "
        "wine_bottle pen pencil",
    },
    "bedroom": {
        "size": (3.5, 6.0),
        "furniture": [
            ("bed", 1, 1, "wall"),
            ("nightstand", 1, 2, "wall"),
            ("desk", 0, 1, "wall"),
            ("chair", 0, 1, "center"),
            ("bookshelf", 0, 1, "wall"),
            ("drawer", 1, 2, "wall"),
            ("safe", 0, 1, "wall"),
            ("laundry_hamper", 0, 1, "wall"),
            ("cabinet", 0, 1, "wall"),
        ],
        "objects": "pillow teddy_bear book laptop cell_phone alarm_clock credit_card key_chain "
        "watch cd pen "
        "pencil basketball box tissue_box candle mug statue remote_control towel",
    },
    "bathroom": {
        "size": (3.0, 4.5),
        "furniture": [
            ("bathtub", 1, 1, "wall"),
            ("sink_vanity", 1, 1, "wall"),
            ("toilet", 1, 1, "wall"),
            ("towel_shelf", 1, 1, "wall"),
            ("laundry_hamper", 0, 1, "wall"),
            ("cabinet", 0, 1, "wall"),
            ("stool", 0, 1, "center"),
        ],
        "objects": "soap_bar soap_bottle spray_bottle toilet_paper towel dish_sponge tissue_box "
        "candle "
        "cell_phone credit_card key_chain watch bottle cup vase book",
    },
}
ROOM_TYPES: tuple[str, ...] = tuple(ROOM_PLANS)

WOODS = np.array([[0.55, 0.38, 0.22], [0.72, 0.55, 0.36], [0.35, 0.24, 0.15], [0.85, 0.78, 0.65]])
PAINTS = np.array(
    [[0.9, 0.88, 0.8], [0.75, 0.82, 0.88], [0.85, 0.78, 0.7], [0.7, 0.8, 0.7], [0.92, 0.85, 0.85]]
)
FLOORS = np.array([[0.6, 0.45, 0.3], [0.45, 0.45, 0.48], [0.75, 0.7, 0.62], [0.35, 0.28, 0.22]])


@dataclass(frozen=True)
class WorldSurface:
    """A receptacle rectangle in the world frame (axis-aligned)."""

    x0: float
    x1: float
    y0: float
    y1: float
    z: float
    clear_height: float
    owner: str

    @property
    def area(self) -> float:
        return max(self.x1 - self.x0, 0.0) * max(self.y1 - self.y0, 0.0)


@dataclass(frozen=True)
class FurnitureSpec:
    """One furniture or openable instance placed in the room.

    Args:
        name: unique instance name, e.g. ``"fridge_0"``.
        object_type: the class name.
        x: footprint centre, world x.
        y: footprint centre, world y.
        z: base elevation (0 on the floor; a counter's height for a microwave).
        yaw: a multiple of pi/2; the model's front (+y local) turned by it.
        model: the geometry.
    """

    name: str
    object_type: str
    x: float
    y: float
    z: float
    yaw: float
    model: FurnitureModel

    @property
    def openable(self) -> bool:
        return self.model.articulation is not None

    def rotation(self) -> np.ndarray:
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        return np.array([[c, -s], [s, c]])

    def to_world(self, local_xy) -> np.ndarray:
        """Local (x, y) points to world (x, y)."""
        return np.asarray(local_xy, float) @ self.rotation().T + (self.x, self.y)

    def rect(self, x0, x1, y0, y1) -> tuple[float, float, float, float]:
        """A local rectangle as a world axis-aligned ``(x0, y0, x1, y1)``."""
        corners = self.to_world([(x0, y0), (x1, y1)])
        lo, hi = corners.min(0), corners.max(0)
        return float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1])

    def footprint(self) -> tuple[float, float, float, float]:
        w, d = self.model.width / 2, self.model.depth / 2
        return self.rect(-w, w, -d, d)

    def front_zone(self) -> tuple[float, float, float, float]:
        """Floor kept free in front, for standing and for doors to swing (5 cm wider)."""
        w, d = self.model.width / 2 + 0.05, self.model.depth / 2
        return self.rect(-w, w, d, d + self.model.clearance)

    def surfaces(self) -> list[WorldSurface]:
        out = []
        for s in self.model.surfaces:
            x0, y0, x1, y1 = self.rect(s.x0, s.x1, s.y0, s.y1)
            out.append(WorldSurface(x0, x1, y0, y1, self.z + s.z, s.clear_height, self.name))
        return out


@dataclass(frozen=True)
class ObjectSpec:
    """One pickupable instance: its fixed shape, colour and scale."""

    name: str
    object_type: str
    parts: tuple[Part, ...]
    half_extents: tuple[float, float, float]
    color: tuple[float, float, float, float]
    scale: float


@dataclass(frozen=True)
class Placement:
    """Where a pickupable rests: OBB centre and yaw, and what holds it."""

    position: tuple[float, float, float]
    yaw: float
    support: str

    def quaternion(self) -> tuple[float, float, float, float]:
        return tuple(float(q) for q in Rotation.from_euler("z", self.yaw).as_quat())


@dataclass(frozen=True)
class SceneSpec:
    """A whole room as data; the goal (walkthrough) state of every episode.

    Args:
        room_type: one of :data:`ROOM_TYPES`.
        seed: the seed it was made from.
        width: room size along x, metres (a multiple of the grid step).
        depth: room size along y, metres.
        floor_color: RGBA.
        wall_colors: RGBA per wall (south, north, west, east).
        furniture: furniture and openables.
        objects: pickupables.
        placements: each object's goal placement, aligned with ``objects``.
        openness: each openable's goal openness, keyed by furniture name.
    """

    room_type: str
    seed: int
    width: float
    depth: float
    floor_color: tuple[float, float, float, float]
    wall_colors: tuple[tuple[float, float, float, float], ...]
    furniture: tuple[FurnitureSpec, ...]
    objects: tuple[ObjectSpec, ...]
    placements: tuple[Placement, ...]
    # Left out of the hash (a dict has none); equality still compares it.
    openness: dict[str, float] = field(hash=False)

    @property
    def wall_height(self) -> float:
        return WALL_HEIGHT

    def grid_shape(self) -> tuple[int, int]:
        return round(self.width / GRID_STEP), round(self.depth / GRID_STEP)

    def cell_centre(self, i: int, j: int) -> tuple[float, float]:
        return (i + 0.5) * GRID_STEP, (j + 0.5) * GRID_STEP

    def surfaces(self) -> list[WorldSurface]:
        return [s for f in self.furniture for s in f.surfaces()]

    def openables(self) -> tuple[FurnitureSpec, ...]:
        return tuple(f for f in self.furniture if f.openable)


def make_scene(room_type: str, seed: int) -> SceneSpec:
    """Generate a room of ``room_type`` from an integer seed.

    Args:
        room_type: one of :data:`ROOM_TYPES`.
        seed: any integer; the same seed always gives the same room.

    Returns:
        The room's :class:`SceneSpec`.

    Raises:
        ValueError: on an unknown room type or a negative seed.

    Examples:
        >>> scene = make_scene("kitchen", 3)
        >>> 15 <= len(scene.objects) <= 40
        True
    """
    if room_type not in ROOM_PLANS:
        raise ValueError(f"unknown room_type {room_type!r}; valid: {', '.join(ROOM_TYPES)}")
    if int(seed) != seed or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    return _make_scene_cached(room_type, int(seed))


@lru_cache(maxsize=160)  # all 120 canonical scenes fit
def _make_scene_cached(room_type: str, seed: int) -> SceneSpec:
    for attempt in range(MAX_ATTEMPTS):
        rng = np.random.default_rng([seed, attempt, ROOM_TYPES.index(room_type)])
        scene = _try_scene(room_type, seed, rng)
        if scene is not None:
            return scene
    raise RuntimeError(f"no valid {room_type} layout for seed {seed} in {MAX_ATTEMPTS} attempts")


def _color(palette: np.ndarray, rng: np.random.Generator) -> tuple[float, float, float, float]:
    base = palette[rng.integers(len(palette))] + rng.uniform(-0.06, 0.06, 3)
    return (*np.clip(base, 0.02, 0.98).tolist(), 1.0)


def _try_scene(room_type: str, seed: int, rng: np.random.Generator) -> SceneSpec | None:
    plan = ROOM_PLANS[room_type]
    width, depth = (GRID_STEP * round(rng.uniform(*plan["size"]) / GRID_STEP) for _ in range(2))
    furniture = _place_furniture(plan["furniture"], width, depth, rng)
    if furniture is None:
        return None
    walls = tuple(_color(PAINTS, rng) for _ in range(4))
    floor = _color(FLOORS, rng)
    scene = SceneSpec(room_type, seed, width, depth, floor, walls, tuple(furniture), (), (), {})
    if not _layout_navigable(scene):
        return None
    objects, placements = _place_objects(scene, plan["objects"].split(), rng)
    if len(objects) < 15:
        return None
    openness = {
        f.name: (0.0 if rng.random() < 0.75 else float(rng.uniform(0.3, 0.6)))
        for f in scene.openables()
    }
    return replace(scene, objects=tuple(objects), placements=tuple(placements), openness=openness)


def _overlaps(a, b, gap=0.0) -> bool:
    return a[0] < b[2] + gap and b[0] < a[2] + gap and a[1] < b[3] + gap and b[1] < a[3] + gap


def _place_furniture(plan, width, depth, rng) -> list[FurnitureSpec] | None:
    placed: list[FurnitureSpec] = []
    counts: dict[str, int] = {}
    for furniture_type, low, high, where in plan:
        for _ in range(int(rng.integers(low, high + 1))):
            index = counts.get(furniture_type, 0)
            spec = _place_one(
                furniture_type, f"{furniture_type}_{index}", where, placed, width, depth, rng
            )
            if spec is None:
                if index < low:
                    return None
                break
            counts[furniture_type] = index + 1
            placed = _attach(placed, spec)
    return placed


def _attach(placed: list[FurnitureSpec], spec: FurnitureSpec) -> list[FurnitureSpec]:
    """Add ``spec``; an item standing on a counter takes that part of its top."""
    if spec.z == 0:
        return [*placed, spec]
    out = []
    for f in placed:
        if (
            f.object_type == "counter"
            and abs(f.model.height - spec.z) < 1e-9
            and _overlaps(f.footprint(), spec.footprint())
        ):
            w = spec.model.width
            s = f.model.surfaces[0]
            f = replace(f, model=replace(f.model, surfaces=(replace(s, x0=s.x0 + w + 0.05),)))
        out.append(f)
    return [*out, spec]


WALL_YAWS = (0.0, math.pi, -math.pi / 2, math.pi / 2)  # against south, north, west, east walls


def _place_one(furniture_type, name, where, placed, width, depth, rng) -> FurnitureSpec | None:
    model = furniture_model(
        furniture_type,
        rng,
        _color(
            WOODS
            if furniture_type not in ("fridge", "toilet", "bathtub", "sink_vanity", "microwave")
            else PAINTS,
            rng,
        ),
    )
    for _ in range(40):
        spec = _candidate(furniture_type, name, where, model, placed, width, depth, rng)
        if spec is not None and _fits(spec, placed, width, depth):
            return spec
    return None


def _candidate(
    furniture_type, name, where, model, placed, width, depth, rng
) -> FurnitureSpec | None:
    w, d = model.width, model.depth
    if where == "on_counter":
        counters = [f for f in placed if f.object_type == "counter"]
        if not counters:
            return None
        c = counters[int(rng.integers(len(counters)))]
        local = (-c.model.width / 2 + w / 2 + 0.02, -c.model.depth / 2 + d / 2 + 0.02)
        x, y = c.to_world([local])[0]
        return FurnitureSpec(name, furniture_type, float(x), float(y), c.model.height, c.yaw, model)
    if where == "wall":
        wall = int(rng.integers(4))
        yaw = WALL_YAWS[wall]
        along = width if wall < 2 else depth
        if along < w + 0.1:
            return None
        t = float(rng.uniform(w / 2 + 0.05, along - w / 2 - 0.05))
        off = d / 2 + 0.01
        x, y = [(t, off), (t, depth - off), (off, t), (width - off, t)][wall]
        return FurnitureSpec(name, furniture_type, x, y, 0.0, yaw, model)
    yaw = float(rng.integers(4)) * math.pi / 2
    margin = 0.9
    if width < 2 * margin + 0.1 or depth < 2 * margin + 0.1:
        return None
    x, y = rng.uniform(margin, width - margin), rng.uniform(margin, depth - margin)
    return FurnitureSpec(name, furniture_type, float(x), float(y), 0.0, yaw, model)


def _fits(spec: FurnitureSpec, placed: list[FurnitureSpec], width: float, depth: float) -> bool:
    if spec.z > 0:
        return all(not (o.z > 0 and _overlaps(o.footprint(), spec.footprint())) for o in placed)
    fp, zone = spec.footprint(), spec.front_zone()
    if fp[0] < 0 or fp[1] < 0 or fp[2] > width or fp[3] > depth:
        return False
    if zone[0] < 0 or zone[1] < 0 or zone[2] > width or zone[3] > depth:
        return False
    for other in placed:
        if other.z > 0:
            continue
        if _overlaps(fp, other.footprint(), 0.05) or _overlaps(zone, other.footprint()):
            return False
        if _overlaps(fp, other.front_zone()):
            return False
    return True


def free_floor(scene: SceneSpec, *, radius: float = AGENT_RADIUS) -> np.ndarray:
    """Grid cells where the agent's disk fits between walls and furniture.

    Args:
        scene: the room.
        radius: the agent's collision radius, metres.

    Returns:
        A bool array of :meth:`SceneSpec.grid_shape`, indexed ``[i, j]`` for
        the cell centred at ``((i + 0.5) * GRID_STEP, (j + 0.5) * GRID_STEP)``.
    """
    nx, ny = scene.grid_shape()
    xs = (np.arange(nx) + 0.5) * GRID_STEP
    ys = (np.arange(ny) + 0.5) * GRID_STEP
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    free = (
        (gx >= radius)
        & (gy >= radius)
        & (gx <= scene.width - radius)
        & (gy <= scene.depth - radius)
    )
    for f in scene.furniture:
        x0, y0, x1, y1 = f.footprint()
        dx = np.maximum(np.maximum(x0 - gx, gx - x1), 0)
        dy = np.maximum(np.maximum(y0 - gy, gy - y1), 0)
        free &= dx * dx + dy * dy >= radius * radius
    return free


def _layout_navigable(scene: SceneSpec) -> bool:
    free = free_floor(scene)
    labels, count = ndimage.label(free)
    if count != 1:
        return False
    cells = np.argwhere(free)
    centres = (cells + 0.5) * GRID_STEP
    for f in scene.furniture:
        x0, y0, x1, y1 = f.footprint()
        dx = np.maximum(np.maximum(x0 - centres[:, 0], centres[:, 0] - x1), 0)
        dy = np.maximum(np.maximum(y0 - centres[:, 1], centres[:, 1] - y1), 0)
        if np.min(np.hypot(dx, dy)) > 0.6:
            return False
    return True


def _place_objects(scene: SceneSpec, preferred: list[str], rng: np.random.Generator):
    target = int(rng.integers(15, 41))
    everything = list(OBJECT_MODELS)
    objects: list[ObjectSpec] = []
    placements: list[Placement] = []
    counts: dict[str, int] = {}
    for _ in range(target * 3):
        if len(objects) >= target:
            break
        pool = preferred if rng.random() < 0.85 else everything
        object_type = pool[int(rng.integers(len(pool)))]
        if counts.get(object_type, 0) >= 3:
            continue
        parts, half, color, scale = object_parts(object_type, rng)
        name = f"{object_type}_{counts.get(object_type, 0)}"
        spec = ObjectSpec(name, object_type, parts, half, color, scale)
        placement = sample_placement(scene, spec, placements, objects, rng)
        if placement is None:
            continue
        counts[object_type] = counts.get(object_type, 0) + 1
        objects.append(spec)
        placements.append(placement)
    return objects, placements


def _floor_regions(scene: SceneSpec) -> list[WorldSurface]:
    return [WorldSurface(0.15, scene.width - 0.15, 0.15, scene.depth - 0.15, 0.0, 2.0, "floor")]


def sample_placement(
    scene: SceneSpec,
    spec: ObjectSpec,
    placements: list[Placement],
    others: list[ObjectSpec],
    rng: np.random.Generator,
    *,
    tries: int = 30,
    avoid: list[Placement] = (),
    floor: bool = False,
) -> Placement | None:
    """Draw a resting place for ``spec`` that collides with nothing.

    Args:
        scene: the room.
        spec: the object to place.
        placements: current placements of ``others``.
        others: the objects already placed (aligned with ``placements``).
        rng: the generator to draw from.
        tries: rejection-sampling attempts.
        avoid: extra placements (of ``others``' goals, say) to keep clear of.
        floor: allow the floor whatever the type's usual placement (shuffles do).

    Returns:
        A :class:`Placement`, or ``None`` if no spot was found.
    """
    model = OBJECT_MODELS[spec.object_type]
    supports: list[WorldSurface] = []
    if model.placement in ("surface", "any"):
        supports += scene.surfaces()
    if model.placement in ("floor", "any") or floor:
        supports += _floor_regions(scene)
    hx, hy, hz = spec.half_extents
    reach = math.hypot(hx, hy)
    supports = [
        s
        for s in supports
        if s.clear_height >= 2 * hz and min(s.x1 - s.x0, s.y1 - s.y0) > 2 * reach
    ]
    if not supports:
        return None
    areas = np.array([s.area for s in supports])
    blockers = [(p, o) for p, o in zip(placements, others, strict=True)] + [
        (p, None) for p in avoid
    ]
    floor_blocks = [f.footprint() for f in scene.furniture] + [
        f.front_zone() for f in scene.openables()
    ]
    for _ in range(tries):
        s = supports[int(rng.choice(len(supports), p=areas / areas.sum()))]
        x = float(rng.uniform(s.x0 + reach, s.x1 - reach))
        y = float(rng.uniform(s.y0 + reach, s.y1 - reach))
        box = (x - reach, y - reach, x + reach, y + reach)
        if s.owner == "floor" and any(_overlaps(box, b, 0.05) for b in floor_blocks):
            continue
        if any(_clash(x, y, s.z, reach, 2 * hz, p, o) for p, o in blockers):
            continue
        return Placement((x, y, s.z + hz), float(rng.uniform(-math.pi, math.pi)), s.owner)
    return None


def _clash(x, y, z, reach, height, placement: Placement, other: ObjectSpec | None) -> bool:
    ox, oy, oz = placement.position
    o_half = other.half_extents if other is not None else (0.15, 0.15, 0.15)
    o_reach = math.hypot(o_half[0], o_half[1])
    if math.hypot(x - ox, y - oy) >= reach + o_reach + 0.02:
        return False
    return z < oz + o_half[2] and oz - o_half[2] < z + height
