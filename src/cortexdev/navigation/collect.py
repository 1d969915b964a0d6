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

__all__ = ["CORNERING", "Config", "TeacherDriver", "collect", "corner_speed", "load_recording"]

CORNERING = {"target_speed": 100.0, "corner_accel": 150.0, "brake_decel": 100.0, "gas_steer_limit": 0.4}
"""The speed control of the closed loop (``TeacherDriver(**CORNERING)``): up to 100 on straights, slowed for the
bends of the desired path ahead (:func:`corner_speed`), gas and brake only with the wheels nearly straight.
First chosen with the noiseless teacher on 10 tracks of ``SeedSequence(100)``, which no evaluation uses
(docs/benchmarks.md): on the two slowest it scored 843 and 901 at the constant 50, 908 and 920 at 70 with the
gas cut, 910 and 923 with ``corner_accel`` 180; on the other eight, 918.5 on average (none below 911). Then
``corner_accel`` went from 180 to 150 for the taught agent, on validation seeds 14-17 (taught 3 rounds in the
loop, 24 unseen tracks): the agent 893.8 against 871.0, with one lap below 700 against three, and the
teacher 914.3 against 914.9; with seeds 6 and 7, over 40 tracks, 900.3 against 888.2. Where the agent
over-steers a few degrees at a fast bend's entry, the slower car does not spin
(docs/design-notes.md#corner_accel)."""


def corner_speed(path, corner_accel: float, brake_decel: float, top_speed: float) -> float:
    """The fastest speed from which every bend of ``path`` can still be taken: ``min(top_speed, min_i sqrt(
    corner_accel / kappa_i + 2 brake_decel d_i))``.

    ``path`` (m, 2) is the desired path in the car's frame (lateral, forward), from the car; ``kappa_i``
    is the turn of the path at its point i (the change of direction over the next segment's length, 1/m),
    for its points 2 to m - 1 (the segment from the car to point 1 follows the car's offset, not the road),
    and ``d_i`` the distance along the path to it. So the car may go at ``sqrt(corner_accel * radius)`` through a
    bend and must be able to brake to it (at ``brake_decel``, m/s^2) before it.
    """
    points = np.vstack([np.zeros((1, 2)), np.asarray(path, dtype=np.float64)])
    steps = np.diff(points, axis=0)
    lengths = np.hypot(steps[:, 0], steps[:, 1])
    directions = np.unwrap(np.arctan2(steps[:, 0], steps[:, 1]))
    if len(steps) < 3:
        return float(top_speed)
    kappa = np.abs(np.diff(directions[1:])) / np.maximum(lengths[2:], 1e-9)
    distance = np.cumsum(lengths)[1:-1]
    squared = corner_accel / np.maximum(kappa, 1e-12) + 2.0 * brake_decel * distance
    return float(min(top_speed, np.sqrt(squared.min())))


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
    """Steer toward the centreline ``lookahead`` tiles ahead, hold a speed, add correlated steering noise.

    By default the speed control is the recordings': gas (0.5) below ``target_speed``, none above. With
    ``corner_accel`` the speed aimed at is :func:`corner_speed` of the desired path given to :meth:`act`
    (``target_speed`` its top), and the brake (0.8) is applied above it; with ``gas_steer_limit``, gas and
    brake are given only while the executed steering is below it in magnitude: CarRacing's car is driven by
    its rear wheels, which lose their grip and spin it when power and a large steering angle meet (at a
    constant 60 without it the teacher left the road on both tracks tried; with it, 70 was safe).
    """

    def __init__(self, steer_gain: float = 2.0, target_speed: float = 50.0, noise_std: float = 0.0,
                 noise_correlation: float = 0.95, random_state=None, *, corner_accel: float | None = None,
                 brake_decel: float = 100.0, gas_steer_limit: float | None = None):
        if not 0.0 <= noise_correlation < 1.0:
            raise ValueError(f"noise_correlation must be in [0, 1), got {noise_correlation}")
        if noise_std < 0:
            raise ValueError(f"noise_std must be >= 0, got {noise_std}")
        for name, value in (("target_speed", target_speed), ("corner_accel", corner_accel),
                            ("brake_decel", brake_decel), ("gas_steer_limit", gas_steer_limit)):
            if value is not None and not (isinstance(value, (int, float)) and np.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a positive number{' or None' if name in ('corner_accel', 'gas_steer_limit') else ''}, got {value!r}")
        self.steer_gain = steer_gain
        self.target_speed = target_speed
        self.noise_std = noise_std
        self.noise_correlation = noise_correlation
        self.corner_accel = corner_accel
        self.brake_decel = brake_decel
        self.gas_steer_limit = gas_steer_limit
        self._rng = np.random.default_rng(random_state)
        self.noise_ = 0.0

    def steer(self, heading: float) -> float:
        """The teacher's steering for a heading (CarRacing steers right for positive values)."""
        return float(np.clip(-self.steer_gain * heading, -1.0, 1.0))

    def act(self, truth: dict, path=None) -> tuple[np.ndarray, float]:
        """(executed action, noiseless teacher steering) for ``info["truth"]`` of :class:`RoadEnv`; ``path`` is
        the observation's desired path, which the speed control reads when ``corner_accel`` is set."""
        rho = self.noise_correlation
        self.noise_ = rho * self.noise_ + np.sqrt(1 - rho * rho) * self.noise_std * self._rng.standard_normal()
        teacher = self.steer(float(truth["heading"]))
        steer = float(np.clip(teacher + self.noise_, -1.0, 1.0))
        speed = float(truth["speed"])
        if self.corner_accel is None:
            target, brake = self.target_speed, 0.0
        else:
            if path is None:
                raise ValueError("this teacher's speed control reads the desired path: pass act(truth, path)")
            target = corner_speed(path, self.corner_accel, self.brake_decel, self.target_speed)
            brake = 0.8 if speed > target + 2.0 else 0.0
        gas = 0.5 if speed < target else 0.0
        if self.gas_steer_limit is not None and abs(steer) >= self.gas_steer_limit:
            gas = brake = 0.0
        action = np.array([steer, gas, brake], dtype=np.float32)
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
