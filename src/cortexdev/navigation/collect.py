"""Recorded drives: the teacher driver with exploration noise on seeded tracks (§2.7.3).

The teacher steers toward the centreline point a few tiles ahead
(``steer = -gain * heading``) and holds a target speed. Exploration noise, an
AR(1) process on the executed steering, lets the car drift off the
centreline and back, so misaligned situations occur, as §2.7.3 says the
exploration of reinforcement learning provides. Each track is one file,
``track_NNN.npz``:

==================  ===================  ==============================================
key                 shape, dtype         what
==================  ===================  ==============================================
``view``            (T, 80, 160, 3) u1   the road view (never the HUD)
``path``            (T, 10, 2) f4        desired path, nearest centreline point's frame
``edge_x``          (T, 6) f4            road-edge crossing per window, frame columns
``boundary_type``   (T, 6) i1            0..4 for a1..a5
``heading``         (T,) f4              teacher heading (rad, counter-clockwise +)
``teacher_steer``   (T,) f4              the teacher's steering, before the noise
``action``          (T, 3) f4            executed steer, gas, brake
``reward``          (T,) f4              CarRacing's reward for the action
``speed``           (T,) f4              m/s
``lateral_offset``  (T,) f4              m from the nearest centreline point, + right
``nearest_tile``    (T,) i4              index of the nearest centreline point
``track_seed``      () i8                the seed of ``reset``
==================  ===================  ==============================================

Row t is what was seen at step t and what was done then.
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

__all__ = ["Config", "TeacherDriver", "collect", "load_recording"]


@dataclass
class Config:
    """A collection run."""

    n_tracks: int = 6
    """Tracks, each from its own seed."""
    n_steps: int = 1000
    """Steps per track after the zoom animation (fewer if the lap ends)."""
    seed: int = 0
    """Seeds the tracks and the noise."""
    steer_gain: float = 2.0
    """Teacher steering per radian of heading."""
    target_speed: float = 50.0
    """Teacher's speed (m/s). At 50 the noiseless teacher completes a lap of an
    unseen track within 1 000 steps (reward 877 and 898 on track seeds 101 and
    102; at 20 it covers under half a lap)."""
    noise_std: float = 0.3
    """Standard deviation of the steering noise."""
    noise_correlation: float = 0.95
    """AR(1) coefficient of the noise per step (0.95: about 20 steps, 0.4 s)."""


class TeacherDriver:
    """Steer toward the centreline ``lookahead`` tiles ahead, hold a speed, add correlated steering noise."""

    def __init__(self, steer_gain: float = 2.0, target_speed: float = 50.0, noise_std: float = 0.0,
                 noise_correlation: float = 0.95, random_state=None):
        if not 0.0 <= noise_correlation < 1.0:
            raise ValueError(f"noise_correlation must be in [0, 1), got {noise_correlation}")
        if noise_std < 0:
            raise ValueError(f"noise_std must be >= 0, got {noise_std}")
        self.steer_gain = steer_gain
        self.target_speed = target_speed
        self.noise_std = noise_std
        self.noise_correlation = noise_correlation
        self._rng = np.random.default_rng(random_state)
        self.noise_ = 0.0

    def steer(self, heading: float) -> float:
        """The teacher's steering for a heading (CarRacing steers right for positive values)."""
        return float(np.clip(-self.steer_gain * heading, -1.0, 1.0))

    def act(self, truth: dict) -> tuple[np.ndarray, float]:
        """(executed action, noiseless teacher steering) for ``info["truth"]`` of :class:`RoadEnv`."""
        rho = self.noise_correlation
        self.noise_ = rho * self.noise_ + np.sqrt(1 - rho * rho) * self.noise_std * self._rng.standard_normal()
        teacher = self.steer(float(truth["heading"]))
        gas = 0.5 if truth["speed"] < self.target_speed else 0.0
        action = np.array([np.clip(teacher + self.noise_, -1.0, 1.0), gas, 0.0], dtype=np.float32)
        return action, teacher


def _drive(env, teacher: TeacherDriver, track_seed: int, n_steps: int) -> dict[str, np.ndarray]:
    rows: dict[str, list] = {key: [] for key in (
        "view", "path", "edge_x", "boundary_type", "heading", "teacher_steer", "action", "reward", "speed",
        "lateral_offset", "nearest_tile")}
    observation, info = env.reset(seed=track_seed)
    for _ in range(n_steps):
        truth = info["truth"]
        action, steer = teacher.act(truth)
        rows["view"].append(observation["view"])
        rows["path"].append(observation["path"])
        for key in ("edge_x", "boundary_type", "heading", "speed", "lateral_offset", "nearest_tile"):
            rows[key].append(truth[key])
        rows["teacher_steer"].append(steer)
        rows["action"].append(action)
        observation, reward, terminated, truncated, info = env.step(action)
        rows["reward"].append(reward)
        if terminated or truncated:
            break
    dtypes = {"view": np.uint8, "boundary_type": np.int8, "nearest_tile": np.int32}
    arrays = {key: np.asarray(value, dtype=dtypes.get(key, np.float32)) for key, value in rows.items()}
    arrays["track_seed"] = np.int64(track_seed)
    return arrays


def collect(config: Config, out: Path, progress=None) -> dict:
    """Drive ``config.n_tracks`` seeded tracks, write ``track_NNN.npz`` and ``metrics.json`` to ``out``.

    ``progress(steps_done)`` is called after each track. Returns the metrics.
    """
    from cortexdev.navigation.env import RoadEnv

    for name in ("n_tracks", "n_steps"):
        if getattr(config, name) < 1:
            raise ValueError(f"{name} must be >= 1, got {getattr(config, name)}")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    env = RoadEnv(max_episode_steps=config.n_steps)
    tracks, done, start = [], 0, time.perf_counter()
    try:
        for i, child in enumerate(np.random.SeedSequence(config.seed).spawn(config.n_tracks)):
            track_seed = int(child.generate_state(1)[0])
            teacher = TeacherDriver(config.steer_gain, config.target_speed, config.noise_std,
                                    config.noise_correlation, random_state=child)
            arrays = _drive(env, teacher, track_seed, config.n_steps)
            path = out / f"track_{i:03d}.npz"
            np.savez_compressed(path, **arrays)
            done += len(arrays["reward"])
            tracks.append({
                "file": path.name, "track_seed": track_seed, "frames": len(arrays["reward"]),
                "reward": float(arrays["reward"].sum()),
                "off_centre_m_rms": float(np.sqrt(np.mean(arrays["lateral_offset"] ** 2))),
                "boundary_type_counts": np.bincount(arrays["boundary_type"].ravel(), minlength=5).tolist(),
            })
            if progress is not None:
                progress(done)
    finally:
        env.close()
    metrics = {"config": asdict(config), "frames": done, "seconds": time.perf_counter() - start, "tracks": tracks}
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2))
    return metrics


def load_recording(path) -> dict[str, np.ndarray]:
    """The arrays of one ``track_NNN.npz`` written by :func:`collect`."""
    with np.load(path, allow_pickle=False) as data:
        return {key: data[key] for key in data.files}
