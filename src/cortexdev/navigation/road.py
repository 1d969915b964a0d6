"""The road view of Gymnasium's CarRacing with ground truth from its track geometry (§2.2).

The dissertation's vehicle saw the road through two cameras; here the camera
is CarRacing's renderer. Each step its 1000×800 drawing surface is resized to
a 160×128 *frame*; the learner sees only the *view*, rows 16-95 of the frame
(160×80×3, the dissertation's image size), because the HUD at the bottom
(rows 112-127) shows speed and steering. Six 80×20 attention windows cut the
view: left-edge windows at x0 = 23 and right-edge windows at x0 = 57, rows
y0 = 16, 36, 56 of the frame.

Ground truth, from the track (``env.unwrapped.track``) and the car's pose:

==================  ============================================================
``edge_x``          (6,) where the window's road edge (left or right) crosses
                    its horizontal centre line, in frame columns: the edge is
                    centreline ± TRACK_WIDTH along the track normal, mapped by
                    the renderer's rotation, zoom and translation
``boundary_type``   (6,) 0..4 for a1..a5: five equal 16-px ranges of the window;
                    an edge left of the window is a1, right of it a5; an edge
                    that turns away before the centre line (``edge_x`` ±inf)
                    is a1 or a5 by the side of the window centre the road went
``heading``         angle (rad, counter-clockwise positive) from the car's
                    heading to the centreline point ``lookahead`` tiles past the
                    nearest one: the teacher's heading
``path``            (10, 2) the next 10 centreline points in metres, relative
                    to the *nearest centreline point and its direction*
                    (lateral, forward): in the car's frame the path alone gives
                    the heading, so the camera would not matter
==================  ============================================================

The first ``SKIP_FRAMES`` = 50 frames after a reset animate the zoom; the
geometry here uses the zoom of the frame, but the frames are skipped anyway.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cortexdev._checks import is_int

__all__ = [
    "FRAME_SHAPE",
    "SKIP_FRAMES",
    "VIEW_ROWS",
    "WINDOW_ORIGINS",
    "WINDOW_SHAPE",
    "WINDOW_SIDES",
    "RoadTruth",
    "attention_windows",
    "boundary_types",
    "detect_edges",
    "frame_from_surface",
    "ground_truth",
    "view_from_frame",
]

FRAME_SHAPE = (128, 160)
"""Rows, columns of the resized render surface."""
VIEW_ROWS = (16, 96)
"""Rows [start, stop) of the frame that form the 160×80 view."""
WINDOW_SHAPE = (20, 80)
"""Rows, columns of an attention window."""
WINDOW_ORIGINS = ((23, 16), (23, 36), (23, 56), (57, 16), (57, 36), (57, 56))
"""(x0, y0) of the six windows in frame coordinates: three left-edge windows, then three right-edge ones."""
WINDOW_SIDES = ("left", "left", "left", "right", "right", "right")
"""The road edge each window attends to."""
N_TYPES = 5
"""Boundary types a1..a5."""
SKIP_FRAMES = 50
"""Frames of CarRacing's zoom animation after a reset (one second at 50 fps)."""
PATH_POINTS = 10
LOOKAHEAD_TILES = 6

# CarRacing's renderer (gymnasium/envs/box2d/car_racing.py): a WINDOW_W × WINDOW_H surface, the car at
# (W/2, H/4) before the vertical flip, world scaled by `zoom` after rotating by -car angle.
_SURFACE = (1000, 800)
_SCALE = FRAME_SHAPE[1] / _SURFACE[0]
_ROAD_GREY = 102.0
# Track indices around the nearest centreline point whose edges can reach the frame.
_BEHIND, _AHEAD = 12, 30


@dataclass(frozen=True)
class RoadTruth:
    """Ground truth of one frame (see the module docstring)."""

    edge_x: np.ndarray
    boundary_type: np.ndarray
    heading: float
    path: np.ndarray
    nearest_tile: int
    lateral_offset: float
    """Signed distance (m) of the car from the nearest centreline point, positive to the track's right."""


def frame_from_surface(surface) -> np.ndarray:
    """CarRacing's drawing surface (``env.unwrapped.surf``) resized to the 160×128 frame, (128, 160, 3) uint8."""
    import pygame

    scaled = pygame.transform.smoothscale(surface, (FRAME_SHAPE[1], FRAME_SHAPE[0]))
    return np.transpose(np.array(pygame.surfarray.pixels3d(scaled)), (1, 0, 2))


def view_from_frame(frame: np.ndarray) -> np.ndarray:
    """The 160×80 view (rows 16-95 of the frame): all a learner may see, (80, 160, 3)."""
    frame = np.asarray(frame)
    if frame.shape[:2] != FRAME_SHAPE:
        raise ValueError(f"expected a frame of shape {FRAME_SHAPE} (+ channels), got {frame.shape}")
    return frame[VIEW_ROWS[0]:VIEW_ROWS[1]]


def attention_windows(view: np.ndarray) -> np.ndarray:
    """The six 80×20 attention windows of a view (or a batch of views), (..., 6, 20, 80, 3)."""
    view = np.asarray(view)
    rows = VIEW_ROWS[1] - VIEW_ROWS[0]
    if view.shape[-3:-1] != (rows, FRAME_SHAPE[1]):
        raise ValueError(f"expected views of {rows}×{FRAME_SHAPE[1]} pixels, got an array of shape {view.shape}")
    height, width = WINDOW_SHAPE
    top = VIEW_ROWS[0]
    return np.stack([view[..., y0 - top:y0 - top + height, x0:x0 + width, :] for x0, y0 in WINDOW_ORIGINS], axis=-4)


def boundary_types(edge_x, n_types: int = N_TYPES) -> np.ndarray:
    """Boundary type 0..n_types-1 (a1..a5 by default) of edge crossings ``edge_x`` (..., 6) in frame columns.

    The window's width is cut into ``n_types`` equal ranges; an edge left of
    the window is the first type, right of it the last.
    """
    if not is_int(n_types) or n_types < 2:
        raise ValueError(f"n_types must be an int >= 2, got {n_types!r}")
    edge_x = np.asarray(edge_x, dtype=np.float64)
    x0 = np.array([x for x, _ in WINDOW_ORIGINS], dtype=np.float64)
    offset = np.nan_to_num(edge_x - x0, nan=0.0)
    width = WINDOW_SHAPE[1] / n_types
    return np.clip(np.floor(offset / width), 0, n_types - 1).astype(np.int64)


def _to_frame(points: np.ndarray, position: np.ndarray, angle: float, zoom: float) -> np.ndarray:
    """World points (n, 2) to continuous frame coordinates (column, row) (n, 2)."""
    c, s = math.cos(-angle), math.sin(-angle)
    d = points - position
    rotated_x = c * d[:, 0] - s * d[:, 1]
    rotated_y = s * d[:, 0] + c * d[:, 1]
    width, height = _SURFACE
    column = (width / 2 + zoom * rotated_x) * _SCALE
    row = (height - height / 4 - zoom * rotated_y) * _SCALE
    return np.stack([column, row], axis=1)


def _crossing(edge: np.ndarray, row: float, start: int) -> float:
    """Column where the polyline ``edge`` (m, 2) first crosses ``row``, walking forward from vertex ``start``, then back; NaN if none."""
    below = edge[:, 1] - row
    crosses = np.flatnonzero((below[:-1] * below[1:] <= 0) & (below[:-1] != below[1:]))
    if not len(crosses):
        return math.nan
    ahead = crosses[crosses >= start]
    j = ahead[0] if len(ahead) else crosses[-1]
    t = below[j] / (below[j] - below[j + 1])
    return float(edge[j, 0] + t * (edge[j + 1, 0] - edge[j, 0]))


def _turned_to(centreline: np.ndarray, start: int, centre: float) -> float:
    """-inf or +inf: the side of column ``centre`` of the road's highest point on screen before it turns back down."""
    rising = np.diff(centreline[start:, 1]) < 0
    top = start + (int(np.argmin(rising)) if not rising.all() else len(rising))
    return -math.inf if centreline[top, 0] < centre else math.inf


def ground_truth(car_racing, lookahead: int = LOOKAHEAD_TILES) -> RoadTruth:
    """Ground truth of CarRacing's current frame, from its track and car (``env.unwrapped``)."""
    from gymnasium.envs.box2d.car_racing import SCALE, TRACK_WIDTH, ZOOM

    track = np.asarray(car_racing.track, dtype=np.float64)  # (n, 4): alpha, beta, x, y
    beta, centre = track[:, 1], track[:, 2:4]
    hull = car_racing.car.hull
    position = np.array([hull.position[0], hull.position[1]])
    angle = float(hull.angle)
    t = float(car_racing.t)
    zoom = 0.1 * SCALE * max(1 - t, 0) + ZOOM * SCALE * min(t, 1)  # the renderer's, zoom animation included
    width = TRACK_WIDTH

    n = len(track)
    nearest = int(np.argmin(np.sum((centre - position) ** 2, axis=1)))
    normal = np.stack([np.cos(beta), np.sin(beta)], axis=1)  # points to the track's right
    forward = np.array([-math.sin(angle), math.cos(angle)])
    # The car's left is the track's left while it drives along the track.
    along = float(forward @ np.array([-math.sin(beta[nearest]), math.cos(beta[nearest])])) >= 0
    local = (nearest + np.arange(-_BEHIND, _AHEAD + 1)) % n
    edges = {
        "left": _to_frame(centre[local] - (width if along else -width) * normal[local], position, angle, zoom),
        "right": _to_frame(centre[local] + (width if along else -width) * normal[local], position, angle, zoom),
    }
    middle = _to_frame(centre[local], position, angle, zoom)
    if not along:  # walk the edges in the car's forward direction
        edges = {side: edge[::-1] for side, edge in edges.items()}
        middle = middle[::-1]
    start = _BEHIND if along else _AHEAD
    edge_x = np.empty(len(WINDOW_ORIGINS))
    for k, (side, (x0, y0)) in enumerate(zip(WINDOW_SIDES, WINDOW_ORIGINS)):
        edge_x[k] = _crossing(edges[side], y0 + WINDOW_SHAPE[0] / 2, start)
        if np.isnan(edge_x[k]):  # the edge turned away before this row: a1 or a5 by where the road went
            edge_x[k] = _turned_to(middle, start, x0 + WINDOW_SHAPE[1] / 2)

    target = centre[(nearest + lookahead) % n] - position
    heading = math.atan2(forward[0] * target[1] - forward[1] * target[0], forward @ target)

    origin, right = centre[nearest], normal[nearest]
    ahead_dir = np.array([-right[1], right[0]])
    points = centre[(nearest + np.arange(1, PATH_POINTS + 1)) % n] - origin
    path = np.stack([points @ right, points @ ahead_dir], axis=1)
    return RoadTruth(
        edge_x=edge_x, boundary_type=boundary_types(edge_x), heading=heading, path=path,
        nearest_tile=nearest, lateral_offset=float((position - origin) @ right),
    )


def detect_edges(view: np.ndarray) -> np.ndarray:
    """Road-edge crossings (6,) found by colour in a view, frame columns; ±inf where the edge is out of sight.

    In each window's centre line (the mean of the two rows beside it), a
    pixel's non-road share is its largest channel deviation from the road's
    grey over that of the plain ground just outside; the road run nearest the
    image centre gives the left and right edges, placed to sub-pixel accuracy
    by summing the shares across the transition. A line with no road takes
    the side of the window centre of the road in the nearest row below.
    An independent check of :func:`ground_truth`, from pixels only.
    """
    view = np.asarray(view, dtype=np.float64)
    if view.shape != (VIEW_ROWS[1] - VIEW_ROWS[0], FRAME_SHAPE[1], 3):
        raise ValueError(f"expected one view of shape (80, 160, 3), got {view.shape}")
    found = np.empty(len(WINDOW_ORIGINS))
    for k, ((x0, y0), side) in enumerate(zip(WINDOW_ORIGINS, WINDOW_SIDES)):
        r = y0 - VIEW_ROWS[0] + WINDOW_SHAPE[0] // 2
        found[k] = _edge_in_row(view[r - 1:r + 1].mean(axis=0), side)
        if np.isnan(found[k]):  # the road turned away before this row: which side of the window did it go?
            nearer = (_road_centre(view[i]) for i in range(r + 1, len(view)))
            below = next((x for x in nearer if not np.isnan(x)), math.nan)
            found[k] = below if np.isnan(below) else math.copysign(math.inf, below - x0 - WINDOW_SHAPE[1] / 2)
    return found


def _road_run(row: np.ndarray):
    """(deviation from road grey, (start, stop) of the road run nearest the image centre or None)."""
    deviation = np.abs(row - _ROAD_GREY).max(axis=1)
    road = deviation < 50.0
    if not road.any():
        return deviation, None
    change = np.flatnonzero(np.diff(road.astype(np.int8))) + 1
    starts = np.concatenate([[0], change])
    stops = np.concatenate([change, [len(road)]])
    runs = [(a, b) for a, b in zip(starts, stops) if road[a]]
    centre = len(road) / 2
    return deviation, min(runs, key=lambda run: 0 if run[0] <= centre < run[1]
                          else min(abs(run[0] - centre), abs(run[1] - centre)))


def _road_centre(row: np.ndarray) -> float:
    _, run = _road_run(row)
    return math.nan if run is None else (run[0] + run[1]) / 2


def _edge_in_row(row: np.ndarray, side: str) -> float:
    deviation, run = _road_run(row)
    if run is None:
        return math.nan
    a, b = run
    if side == "left":
        if a < 2:
            return -math.inf
        share = np.clip(deviation[a - 1:a + 1] / deviation[a - 2], 0.0, 1.0)
        return float(a - 1 + share.sum())
    if b > len(deviation) - 2:
        return math.inf
    share = np.clip(deviation[b - 1:b + 1] / deviation[b + 1], 0.0, 1.0)
    return float(b + 1 - share.sum())
