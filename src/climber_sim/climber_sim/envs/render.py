"""Pictures of one robot: a one-line gait picture (``ansi``) and a small drawing (``rgb_array``).

The line uses the gait diagram's notation (:func:`gait_trainer.gaits.stance_pattern`): one
character per leg in leg order (``L1 R1 L2 R2 ...``), ``#`` a planted foot, ``.`` a foot off the
wall, then the movement flag and the step's outcome, e.g. ``   12 #..# +1 ok``.

The drawing is plain numpy (no plotting library): the body from above, the front row at the
top, each foot a square beside its hip, forward when its swing piston is at the front; green
sealed, orange raised, yellow down but unsealed, grey disabled. Stripes on the wall move with
the distance travelled.
"""
from __future__ import annotations

import numpy as np

from climber_sim.model import FAILURE_NAMES, RobotState

SIZE = 96
WALL, STRIPE, BODY = (235, 235, 235), (205, 205, 205), (70, 100, 200)
SEALED, RAISED, UNSEALED, DISABLED = (30, 170, 50), (250, 150, 0), (230, 210, 40), (130, 130, 130)
#: pixels the wall moves per 5 cm move
PIXELS_PER_M = 80.0


def gait_line(state: RobotState, moved: int, failure: int, step: int, robot: int = 0) -> str:
    """``step pattern moved outcome`` of robot ``robot`` after a step."""
    pattern = "".join("#" if c else "." for c in state.contact[robot])
    return f"{step:5d} {pattern} {int(moved):+d} {FAILURE_NAMES[int(failure)]}"


def _box(img: np.ndarray, cy: float, cx: float, half_h: float, half_w: float,
         colour: tuple[int, int, int]) -> None:
    h, w = img.shape[:2]
    y0, y1 = max(0, int(round(cy - half_h))), min(h, int(round(cy + half_h)) + 1)
    x0, x1 = max(0, int(round(cx - half_w))), min(w, int(round(cx + half_w)) + 1)
    img[y0:y1, x0:x1] = colour


def _foot_colour(state: RobotState, robot: int, leg: int) -> tuple[int, int, int]:
    if state.disabled[robot, leg]:
        return DISABLED
    if state.lift[robot, leg]:
        return RAISED
    return SEALED if state.contact[robot, leg] else UNSEALED


def draw(state: RobotState, robot: int = 0, size: int = SIZE) -> np.ndarray:
    """(size, size, 3) uint8 picture of robot ``robot``."""
    n = state.lift.shape[1]
    rows = n // 2
    img = np.empty((size, size, 3), np.uint8)
    img[:] = WALL
    offset = int(state.distance[robot] * PIXELS_PER_M) % 16
    for y in range(offset - 16, size, 16):
        _box(img, y, size / 2, 1, size, STRIPE)
    pitch = size / (rows + 1)
    half_len = pitch * (rows - 1) / 2 + size * 0.08
    _box(img, size / 2, size / 2, half_len, size * 0.14, BODY)
    foot = size * 0.06
    for i in range(n):
        row, side = divmod(i, 2)
        cy = pitch * (row + 1) - (size * 0.07 if state.swing[robot, i] else -size * 0.07)
        cx = size / 2 + (-1 if side == 0 else 1) * size * 0.3
        _box(img, pitch * (row + 1), (cx + size / 2) / 2, 1, size * 0.15, BODY)
        grow = 0.0 if state.lift[robot, i] else 1.0
        _box(img, cy, cx, foot + grow, foot + grow, _foot_colour(state, robot, i))
    return img
