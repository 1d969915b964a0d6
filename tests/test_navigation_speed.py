"""The closed loop's speed control: corner_speed against its formula, the teacher's gas, brake and gas cut."""

import numpy as np
import pytest

pytest.importorskip("gymnasium")
pytest.importorskip("Box2D")
pytest.importorskip("pygame")

from cortexdev.experiments import navigation  # noqa: E402
from cortexdev.navigation.collect import CORNERING, TeacherDriver, corner_speed  # noqa: E402
from cortexdev.navigation.env import RoadEnv  # noqa: E402

STEP = 3.5  # metres between centreline points


def _arc(radius: float, start: float, n: int = 10) -> np.ndarray:
    """n path points STEP apart: straight ahead for ``start`` metres, then a left bend of ``radius``."""
    points, s = [], STEP
    for _ in range(n):
        if s <= start:
            points.append((0.0, s))
        else:
            angle = (s - start) / radius
            points.append((-radius * (1 - np.cos(angle)), start + radius * np.sin(angle)))
        s += STEP
    return np.array(points)


def test_corner_speed_on_a_straight_is_the_top_speed():
    assert corner_speed(_arc(1e9, 0.0), 180.0, 100.0, 100.0) == 100.0


@pytest.mark.parametrize("radius", [10.0, 20.0, 40.0])
def test_corner_speed_of_a_bend_from_the_car_is_sqrt_accel_radius_plus_the_braking(radius):
    # the turn between two chords is STEP / radius over a chord of ~STEP: kappa ~ 1/radius; the first point
    # whose turn is read is the path's second, 2 STEP along it, so the speed is sqrt(a R + 2 b 2 STEP)
    expected = np.sqrt(180.0 * radius + 2 * 100.0 * 2 * STEP)
    assert corner_speed(_arc(radius, 0.0), 180.0, 100.0, 1e3) == pytest.approx(expected, rel=0.02)


def test_corner_speed_grows_with_the_radius_and_the_distance_to_the_bend():
    by_radius = [corner_speed(_arc(r, 0.0), 180.0, 100.0, 1e3) for r in (8.0, 15.0, 30.0)]
    by_distance = [corner_speed(_arc(12.0, d), 180.0, 100.0, 1e3) for d in (0.0, 10.0, 20.0)]
    assert np.all(np.diff(by_radius) > 0) and np.all(np.diff(by_distance) > 0)
    # a bend 20 m ahead at braking 100 m/s^2: sqrt(a R + 2 b d) with d at least 20
    assert by_distance[2] >= np.sqrt(180.0 * 12.0 + 2 * 100.0 * 20.0) * 0.98


def test_default_teacher_keeps_the_recordings_speed_control():
    teacher = TeacherDriver()
    slow, _ = teacher.act({"heading": 0.9, "speed": 30.0})
    fast, _ = teacher.act({"heading": 0.0, "speed": 60.0})
    assert slow.tolist() == pytest.approx([-1.0, 0.5, 0.0]) and fast.tolist() == pytest.approx([0.0, 0.0, 0.0])


def test_cornering_teacher_accelerates_brakes_and_cuts_the_gas_in_a_turn():
    teacher, bend = TeacherDriver(2.0, **CORNERING), _arc(10.0, 0.0)
    limit = corner_speed(bend, CORNERING["corner_accel"], CORNERING["brake_decel"], CORNERING["target_speed"])
    accelerate, _ = teacher.act({"heading": 0.0, "speed": limit - 10}, bend)
    brake, _ = teacher.act({"heading": 0.0, "speed": limit + 10}, bend)
    turning, steer = teacher.act({"heading": 0.3, "speed": limit - 10}, bend)  # steer -0.6: past the limit 0.4
    assert accelerate[1:].tolist() == [0.5, 0.0] and brake[1:].tolist() == pytest.approx([0.0, 0.8])
    assert steer == pytest.approx(-0.6) and turning.tolist() == pytest.approx([-0.6, 0.0, 0.0])
    with pytest.raises(ValueError, match="desired path"):
        teacher.act({"heading": 0.0, "speed": 0.0})


@pytest.mark.parametrize("name, value", [("corner_accel", -1.0), ("brake_decel", 0.0), ("gas_steer_limit", np.nan),
                                         ("target_speed", "fast")])
def test_teacher_refuses_bad_speed_settings(name, value):
    with pytest.raises(ValueError, match=name):
        TeacherDriver(**{**CORNERING, name: value})


def test_closed_loop_speed_control_is_the_configs():
    constant = navigation.drive_teacher(navigation.Config(speed_control="constant"))
    cornering = navigation.drive_teacher(navigation.Config())
    assert (constant.target_speed, constant.corner_accel, constant.gas_steer_limit) == (50.0, None, None)
    assert {key: getattr(cornering, key) for key in CORNERING} == CORNERING
    with pytest.raises(ValueError, match="speed_control"):
        navigation.drive_teacher(navigation.Config(speed_control="fast"))


def test_cornering_teacher_goes_faster_and_stays_on_the_road():
    """200 steps of one track: the cornering control covers more tiles than the constant 50, inside the road."""
    env, covered = RoadEnv(max_episode_steps=200), {}
    for control in ("constant", "cornering"):
        teacher = navigation.drive_teacher(navigation.Config(speed_control=control))
        observation, info = env.reset(seed=3)
        offsets, done = [], False
        while not done:
            action, _ = teacher.act(info["truth"], observation["path"])
            observation, _, terminated, truncated, info = env.step(action)
            offsets.append(abs(float(info["truth"]["lateral_offset"])))
            done = terminated or truncated
        covered[control] = int(info["truth"]["tiles_visited"])
        assert max(offsets) < 40 / 6  # inside TRACK_WIDTH
    env.close()
    assert covered["cornering"] > 1.1 * covered["constant"]


def test_cli_refuses_an_unknown_speed_control(tmp_path):
    from typer.testing import CliRunner

    from cortexdev.cli import app

    for command in ("drive", "table"):
        result = CliRunner().invoke(app, ["navigation", command, "--out", str(tmp_path / command), "--speed-control", "fast"])
        assert result.exit_code == 2 and "--speed-control" in result.output and "cornering" in result.output
        assert not (tmp_path / command).exists()
