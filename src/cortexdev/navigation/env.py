"""CarRacing seen through the road view: a Gymnasium environment whose observation is what the agent may see.

:class:`RoadEnv` owns a ``CarRacing`` (``gymnasium[box2d]``, continuous
actions: steer, gas, brake) and replaces its 96×96 top-down image (which
shows the HUD) by the 160×80 road view and the desired path
(:mod:`cortexdev.navigation.road`). It skips the zoom animation on reset and
puts the ground truth in ``info["truth"]``, for teachers and for evaluation,
never for the learner. It is an environment of its own rather than a
``gymnasium.Wrapper`` so that ``check_env`` checks this observation, not
CarRacing's.
"""

from __future__ import annotations

import os

import numpy as np

from cortexdev._checks import is_int
from cortexdev.navigation import road

__all__ = ["ENV_ID", "RoadEnv"]

ENV_ID = "cortexdev/RoadView-v0"

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")  # pygame draws off-screen; no display is needed

import gymnasium as gym  # noqa: E402
from gymnasium import spaces  # noqa: E402
from gymnasium.envs.box2d.car_racing import TRACK_DETAIL_STEP, CarRacing  # noqa: E402

_PATH_BOUND = float((road.PATH_POINTS + 1) * TRACK_DETAIL_STEP)


class RoadEnv(gym.Env):
    """CarRacing-v3 observed as ``{"view": (80, 160, 3) uint8, "path": (10, 2) float32}``.

    Parameters
    ----------
    render_mode : None or "rgb_array"
        ``"rgb_array"`` renders the whole 160×128 frame, HUD included (for people).
    max_episode_steps : int, default 1000
        Steps after the skipped zoom frames until ``truncated``.
    lap_complete_percent : float, default 0.95
        As in CarRacing.

    ``info["truth"]`` holds, as arrays: ``edge_x`` (6,), ``boundary_type`` (6,),
    ``heading`` (), ``nearest_tile`` (), ``lateral_offset`` (), ``speed`` ()
    and ``tiles_visited`` ().
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 50}

    def __init__(self, render_mode: str | None = None, max_episode_steps: int = 1000,
                 lap_complete_percent: float = 0.95):
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        if not is_int(max_episode_steps) or max_episode_steps < 1:
            raise ValueError(f"max_episode_steps must be a positive int, got {max_episode_steps!r}")
        self.render_mode = render_mode
        self.max_episode_steps = max_episode_steps
        self.car_racing = CarRacing(lap_complete_percent=lap_complete_percent)
        self.action_space = self.car_racing.action_space
        rows = road.VIEW_ROWS[1] - road.VIEW_ROWS[0]
        self.observation_space = spaces.Dict({
            "view": spaces.Box(0, 255, (rows, road.FRAME_SHAPE[1], 3), np.uint8),
            "path": spaces.Box(-_PATH_BOUND, _PATH_BOUND, (road.PATH_POINTS, 2), np.float32),
        })
        self._frame = None
        self._steps = 0

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self.car_racing.reset(seed=seed)
        for _ in range(road.SKIP_FRAMES):
            self.car_racing.step(np.zeros(3, dtype=np.float32))
        self._steps = 0
        observation, info = self._observe()
        return observation, info

    def step(self, action):
        if self._frame is None:
            raise RuntimeError("call reset() before step()")
        action = np.asarray(action, dtype=np.float32)
        if action.shape != (3,) or not np.all(np.isfinite(action)):
            raise ValueError(f"action must be 3 finite numbers (steer, gas, brake), got {action!r}")
        _, reward, terminated, _, car_info = self.car_racing.step(np.clip(action, self.action_space.low,
                                                                          self.action_space.high))
        self._steps += 1
        observation, info = self._observe()
        info.update(car_info)
        return observation, float(reward), bool(terminated), self._steps >= self.max_episode_steps, info

    def render(self):
        if self.render_mode == "rgb_array":
            return None if self._frame is None else self._frame.copy()
        return None

    def close(self):
        self.car_racing.close()

    def _observe(self):
        self._frame = road.frame_from_surface(self.car_racing.surf)
        truth = road.ground_truth(self.car_racing)
        speed = float(np.hypot(*self.car_racing.car.hull.linearVelocity))
        observation = {
            "view": road.view_from_frame(self._frame).copy(),
            "path": np.clip(truth.path, -_PATH_BOUND, _PATH_BOUND).astype(np.float32),
        }
        info = {"truth": {
            "edge_x": truth.edge_x, "boundary_type": truth.boundary_type, "heading": np.float64(truth.heading),
            "nearest_tile": np.int64(truth.nearest_tile), "lateral_offset": np.float64(truth.lateral_offset),
            "speed": np.float64(speed), "tiles_visited": np.int64(self.car_racing.tile_visited_count),
        }}
        return observation, info


if ENV_ID not in gym.registry:
    gym.register(id=ENV_ID, entry_point="cortexdev.navigation.env:RoadEnv")
