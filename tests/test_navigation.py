import json

import numpy as np
import pytest

pytest.importorskip("gymnasium")
pytest.importorskip("Box2D")
pytest.importorskip("pygame")

import gymnasium as gym  # noqa: E402
from gymnasium.utils.env_checker import check_env  # noqa: E402
from typer.testing import CliRunner  # noqa: E402

from cortexdev.cli import app  # noqa: E402
from cortexdev.navigation import road  # noqa: E402
from cortexdev.navigation.collect import Config, TeacherDriver, collect, load_recording  # noqa: E402
from cortexdev.navigation.env import ENV_ID, RoadEnv  # noqa: E402


@pytest.fixture(scope="module")
def recordings(tmp_path_factory):
    """Two noisy teacher drives of 200 steps each."""
    out = tmp_path_factory.mktemp("recordings")
    collect(Config(n_tracks=2, n_steps=200, seed=5), out)
    return [load_recording(out / f"track_{i:03d}.npz") for i in range(2)]


def test_ground_truth_boundary_types_agree_with_a_colour_edge_detector(recordings):
    views = np.concatenate([r["view"] for r in recordings])
    truth_x = np.concatenate([r["edge_x"] for r in recordings])
    truth = np.concatenate([r["boundary_type"] for r in recordings])
    found = np.array([road.detect_edges(view) for view in views])
    agree = (road.boundary_types(found) == truth) & ~np.isnan(found)
    assert agree.mean() >= 0.98, agree.mean()
    both = np.isfinite(found) & np.isfinite(truth_x)
    error = np.abs(truth_x[both] - found[both])
    assert both.mean() > 0.8
    assert np.mean(error < 0.3) >= 0.95  # sub-pixel: the geometry is the renderer's
    assert len(np.unique(truth)) >= 4  # the noise brings the edges through most ranges


def test_view_windows_and_boundary_types():
    frame = np.arange(128 * 160 * 3, dtype=np.int64).reshape(128, 160, 3)
    view = road.view_from_frame(frame)
    assert view.shape == (80, 160, 3)
    np.testing.assert_array_equal(view, frame[16:96])
    windows = road.attention_windows(view)
    assert windows.shape == (6, 20, 80, 3)
    for window, (x0, y0) in zip(windows, road.WINDOW_ORIGINS):
        np.testing.assert_array_equal(window, frame[y0:y0 + 20, x0:x0 + 80])
    assert road.attention_windows(np.stack([view, view])).shape == (2, 6, 20, 80, 3)
    x0 = np.array([23, 23, 23, 57, 57, 57])
    np.testing.assert_array_equal(road.boundary_types(x0 + [-5, 0, 15.9, 16, 79.9, 200]), [0, 0, 0, 1, 4, 4])
    np.testing.assert_array_equal(road.boundary_types(x0 + [33, 50, 64, 47.9, 32, -np.inf]), [2, 3, 4, 2, 2, 0])
    with pytest.raises(ValueError, match="frame"):
        road.view_from_frame(np.zeros((96, 96, 3)))


def test_env_passes_check_env_and_hides_the_hud():
    env = gym.make(ENV_ID, render_mode="rgb_array")
    check_env(env.unwrapped, skip_render_check=False)
    observation, info = env.reset(seed=2)
    frame = env.render()
    assert frame.shape == (128, 160, 3)
    np.testing.assert_array_equal(observation["view"], frame[16:96])
    assert frame[112:].mean() < frame[16:96].mean() / 2  # the black HUD strip, outside the view
    truth = info["truth"]
    # On reset the car sits on the first centreline point, aligned: centred edges, path straight ahead.
    np.testing.assert_array_equal(truth["boundary_type"], [2] * 6)
    assert abs(float(truth["lateral_offset"])) < 0.01 and abs(float(truth["heading"])) < 0.05
    np.testing.assert_allclose(observation["path"][0], [0.0, 3.5], atol=0.2)
    env.close()


def test_runs_are_reproducible_from_the_seed(tmp_path):
    env = RoadEnv()
    runs = []
    for _ in range(2):
        observation, info = env.reset(seed=11)
        teacher = TeacherDriver(noise_std=0.3, random_state=4)
        views = [observation["view"]]
        for _ in range(10):
            action, _ = teacher.act(info["truth"])
            observation, _, _, _, info = env.step(action)
            views.append(observation["view"])
        runs.append(np.stack(views))
    np.testing.assert_array_equal(runs[0], runs[1])
    env.close()
    a, b = (collect(Config(n_tracks=1, n_steps=5, seed=9), tmp_path / name) for name in "ab")
    ra, rb = (load_recording(tmp_path / name / "track_000.npz") for name in "ab")
    assert ra.keys() == rb.keys()
    for key in ra:
        np.testing.assert_array_equal(ra[key], rb[key])


def test_path_is_relative_to_the_nearest_centreline_point(recordings):
    r = recordings[0]
    # Frames with the same nearest point share the path, whatever the car's offset and yaw.
    tiles = r["nearest_tile"]
    for tile in np.unique(tiles):
        same = r["path"][tiles == tile]
        np.testing.assert_allclose(same, same[0][None].repeat(len(same), 0), atol=1e-5)
    steps = np.linalg.norm(np.diff(r["path"], axis=1), axis=2)
    np.testing.assert_allclose(steps, 3.5, atol=0.1)  # one tile between points


def test_teacher_without_noise_stays_on_the_road():
    env = RoadEnv()
    observation, info = env.reset(seed=3)
    teacher = TeacherDriver(noise_std=0.0)
    offsets, tiles = [], []
    for _ in range(200):
        action, _ = teacher.act(info["truth"])
        observation, _, terminated, truncated, info = env.step(action)
        offsets.append(float(info["truth"]["lateral_offset"]))
        tiles.append(int(info["truth"]["tiles_visited"]))
    env.close()
    assert np.max(np.abs(offsets)) < 40 / 6  # inside TRACK_WIDTH
    assert tiles[-1] > 20


def test_cli_collect_writes_recordings(tmp_path):
    out = tmp_path / "rec"
    result = CliRunner().invoke(app, ["navigation", "collect", "--out", str(out), "--tracks", "2", "--steps", "4",
                                      "--seed", "3"])
    assert result.exit_code == 0, result.output
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["frames"] == 8 and len(metrics["tracks"]) == 2
    seeds = set()
    for row in metrics["tracks"]:
        r = load_recording(out / row["file"])
        assert r["view"].shape == (4, 80, 160, 3) and r["view"].dtype == np.uint8
        assert r["boundary_type"].shape == (4, 6) and r["path"].shape == (4, 10, 2) and r["action"].shape == (4, 3)
        seeds.add(int(r["track_seed"]))
    assert len(seeds) == 2
