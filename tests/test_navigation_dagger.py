"""Teaching in the closed loop (DAgger) and the closed loop over seeds: ``experiments.navigation``, ``navigation drive``."""

import json
import time
from dataclasses import replace

import numpy as np
import pytest

pytest.importorskip("gymnasium")
pytest.importorskip("Box2D")
pytest.importorskip("pygame")

from typer.testing import CliRunner  # noqa: E402

from cortexdev.cli import app  # noqa: E402
from cortexdev.experiments import navigation  # noqa: E402
from cortexdev.experiments import navigation_report as report  # noqa: E402
from cortexdev.navigation.env import RoadEnv  # noqa: E402

TINY = navigation.Config(n_tracks=2, n_steps=12, covert_epochs=1, cnn=False, literal=False, table=False,
                         n_drive_tracks=1, drive_steps=5, n_timed=2)
"""Two recorded tracks of 12 steps, one unseen track of 5 steps: the drives are short, not good."""


def _teach(config):
    tracks = navigation._load(config, lambda description: None)
    agents = navigation.train_agents(tracks, config)
    unseen = navigation.unseen_tracks(config)
    taught, teaching = navigation.teach(agents, tracks, config,
                                        lambda agent: navigation.closed_loop(agent, unseen, config))
    return tracks, agents, taught, teaching


def test_teaching_tracks_are_new_tracks_never_the_unseen_or_recorded_ones():
    config = replace(TINY, n_tracks=6, n_drive_tracks=5, teach_rounds=3, teach_tracks=2)
    rounds = navigation.teaching_tracks(config)
    assert [len(seeds) for seeds in rounds] == [2, 2, 2]
    recorded = navigation.unseen_tracks(replace(config, n_tracks=0, n_drive_tracks=6))  # children 0..5, as collect's
    taught = {seed for seeds in rounds for seed in seeds}
    assert len(taught) == 6 and not taught & set(navigation.unseen_tracks(config)) and not taught & set(recorded)
    # More rounds add tracks after the first rounds' and keep theirs.
    assert navigation.teaching_tracks(replace(config, teach_rounds=4))[:3] == rounds


def test_a_round_labels_every_state_driven_and_the_agent_learns_the_labels():
    config = replace(TINY, teach_rounds=1, teach_tracks=1, teach_steps=8, teach_beta=0.5, teach_heading="incremental")
    tracks, agents, taught, teaching = _teach(config)
    (drive,), (frames,) = teaching["rounds"][0]["drives"], taught
    # The aggregate grows by exactly the frames driven: one labelled frame a step.
    assert drive["steps"] == 8 and len(frames["heading"]) == 8 and frames["view"].shape == (8, 80, 160, 3)
    assert teaching["rounds"][0]["frames"] == 8 and teaching["rounds"][0]["beta"] == 0.5
    assert [point["teaching_frames"] for point in teaching["curve"]] == [0, 8]
    assert drive["track_seed"] == navigation.teaching_tracks(config)[0][0]
    # The labels are the ground truth of the states driven: the first is the reset's.
    env = RoadEnv()
    try:
        observation, info = env.reset(seed=drive["track_seed"])
    finally:
        env.close()
    assert frames["heading"][0] == np.float32(info["truth"]["heading"])
    np.testing.assert_array_equal(frames["view"][0], observation["view"])
    # The agent learned the labels: its heading on the teaching frames is the teacher's within the tolerance
    # under which the teacher does not impose his (step 10), but where a frame's input is nearest another
    # frame's prototype (a car standing still sees the same road twice).
    agent = agents["LBIHDR"]
    error = np.abs(agent.predict(frames["view"], frames["path"]) - frames["heading"])
    assert np.mean(error <= agent.heading_tolerance + 1e-6) >= 0.9 and error.max() < 3 * agent.heading_tolerance, error
    assert agent.n_frames_seen_ == sum(len(t["heading"]) for t in tracks) * config.covert_epochs + 8


def test_aggregate_heading_relearns_every_frame_through_the_covert_level_as_it_now_is():
    """teach_heading="aggregate": the heading tree is new and holds the recording and the round's frames, each
    read through the taught covert level; the covert level learned the round's frames as incrementally."""
    config = replace(TINY, teach_rounds=1, teach_tracks=1, teach_steps=8, teach_heading="aggregate")
    tracks, agents, taught, teaching = _teach(config)
    _, incremental, _, _ = _teach(replace(config, teach_heading="incremental"))
    agent = agents["LBIHDR"]
    every = tracks + taught
    views, headings = (np.concatenate([t[key] for t in every]) for key in ("view", "heading"))
    assert agent.n_frames_seen_ == incremental["LBIHDR"].n_frames_seen_
    np.testing.assert_array_equal(agent.locate(views), incremental["LBIHDR"].locate(views))
    # Every frame so far is a prototype of the new tree (merge threshold 0), taught once.
    assert teaching["rounds"][0]["heading_frames"] == len(headings) and agent.heading_.n_prototypes_ == len(headings)
    assert agent.imposed_ == teaching["rounds"][0]["imposed"] <= len(headings)


def test_beta_one_is_the_teacher_driving_and_beta_zero_the_agent():
    """At beta 1 the teaching drive is the teacher's own drive; at beta 0 the agent steers every step."""
    config = replace(TINY, teach_rounds=1, teach_tracks=1, teach_steps=6, teach_beta=1.0)
    _, _, _, teaching = _teach(config)
    drive = teaching["rounds"][0]["drives"][0]
    teacher = navigation.closed_loop(None, [drive["track_seed"]], replace(config, drive_steps=6))["drives"][0]
    assert drive["agent_steps"] == 0 and {key: drive[key] for key in teacher} == teacher
    _, _, _, teaching = _teach(replace(config, teach_beta=0.0))
    drive = teaching["rounds"][0]["drives"][0]
    assert drive["agent_steps"] == drive["steps"] == 6 and drive["taken_over"] == 0


def test_the_teacher_takes_the_wheel_off_the_road():
    """A teaching step off the road (beyond teach_take_over road half-widths, or turned more than 90 degrees from
    the heading) is the teacher's, whatever the draw; on the road the draw decides."""
    from gymnasium.envs.box2d.car_racing import TRACK_WIDTH

    class Fixed:
        def predict(self, views, paths):
            return np.full(len(views), 0.25)

    observation = {"view": np.zeros((80, 160, 3), np.uint8), "path": np.zeros((10, 2))}
    cases = [  # (drawn, lateral offset, teacher heading) -> heading steered, off the road
        ((False, 0.0, 0.1), (0.25, False)),
        ((False, 1.4 * TRACK_WIDTH, 0.1), (0.25, False)),
        ((False, -1.6 * TRACK_WIDTH, 0.1), (0.1, True)),
        ((False, 0.0, 2.0), (2.0, True)),
        ((True, 0.0, 0.1), (0.1, False)),
        ((True, 1.6 * TRACK_WIDTH, -0.3), (-0.3, True)),
    ]
    off_road = []
    draws = iter([drawn for (drawn, _, _), _ in cases])
    for (_, offset, heading), (steered, _) in cases:
        truth = {"lateral_offset": offset, "heading": heading}
        assert navigation._teaching_heading(Fixed(), draws, 1.5, off_road, observation, truth) == pytest.approx(steered)
    assert off_road == [off for _, (_, off) in cases]
    for bad in (0.0, -1.0, True, "1.5", float("nan")):
        with pytest.raises(ValueError, match="teach_take_over"):
            navigation._check_teaching(replace(TINY, teach_take_over=bad), on_cluster=False)
    for bad in ("skip", None, True):
        with pytest.raises(ValueError, match="teach_off_road"):
            navigation._check_teaching(replace(TINY, teach_off_road=bad), on_cluster=False)


def test_runs_are_the_stretches_of_kept_steps():
    assert navigation._runs(np.array([], bool)) == []
    assert navigation._runs(np.array([True, True, False, True, False, False, True])) == [(0, 2), (3, 4), (6, 7)]
    assert navigation._runs(np.array([False, False])) == [] and navigation._runs(np.ones(3, bool)) == [(0, 3)]


def test_off_road_steps_are_dropped_from_the_round_and_kept_on_request(monkeypatch):
    """With teach_off_road="drop" a round's frames are its drive's on-road states, each run of them a track, in
    order; "keep" labels every state. A take-over at 0.05 road half-widths calls many states off the road."""
    masks = []

    def recording(agent, draws, take_over, off_road, observation, truth):
        if not off_road:
            masks.append(off_road)
        return teaching_heading(agent, draws, take_over, off_road, observation, truth)

    teaching_heading = navigation._teaching_heading
    monkeypatch.setattr(navigation, "_teaching_heading", recording)
    config = replace(TINY, teach_rounds=1, teach_tracks=1, teach_steps=40, teach_beta=0.0, teach_take_over=0.05,
                     teach_heading="incremental")
    _, _, (every,), teaching = _teach(replace(config, teach_off_road="keep"))
    (drive,) = teaching["rounds"][0]["drives"]
    assert drive["steps"] == len(every["heading"]) == teaching["rounds"][0]["frames"] == 40 and drive["dropped"] == 0
    off = np.array(masks.pop(), dtype=bool)
    assert len(off) == 40 and drive["off_road"] == off.sum() and 0 < off.sum() < 40
    _, _, dropped, teaching = _teach(config)
    (same,) = teaching["rounds"][0]["drives"]
    # The same drive (labels do not steer it); its off-road steps are left out, each on-road run is a track.
    np.testing.assert_array_equal(np.array(masks.pop(), dtype=bool), off)
    assert {key: same[key] for key in ("reward", "steps", "off_road", "taken_over", "agent_steps")} == \
        {key: drive[key] for key in ("reward", "steps", "off_road", "taken_over", "agent_steps")}
    assert same["dropped"] == off.sum() and drive["taken_over"] == off.sum() and drive["agent_steps"] == 40 - off.sum()
    assert [len(track["heading"]) for track in dropped] == [stop - start for start, stop in navigation._runs(~off)]
    for key in ("view", "path", "edge_x", "heading"):
        np.testing.assert_array_equal(np.concatenate([track[key] for track in dropped]), every[key][~off])
    assert teaching["rounds"][0]["frames"] == teaching["curve"][-1]["teaching_frames"] == 40 - off.sum()


def _closed_loop_written_out(agent, track_seeds, config):
    """The closed loop as it stood before teaching: one teacher, each step the agent's heading in the teacher's."""
    from cortexdev.navigation.collect import CORNERING, TeacherDriver

    speed = CORNERING if config.speed_control == "cornering" else {"target_speed": config.target_speed}
    env, teacher, drives = RoadEnv(max_episode_steps=config.drive_steps), TeacherDriver(config.steer_gain, **speed), []
    for seed in track_seeds:
        observation, info = env.reset(seed=int(seed))
        total, steps, done = 0.0, 0, False
        while not done:
            truth = dict(info["truth"])
            if agent is not None:
                truth["heading"] = float(agent.predict(observation["view"][None], observation["path"][None])[0])
            action, _ = teacher.act(truth, observation["path"])
            observation, reward, terminated, truncated, info = env.step(action)
            total, steps, done = total + reward, steps + 1, terminated or truncated
        drives.append({"track_seed": int(seed), "reward": float(total), "steps": steps,
                       "tiles_fraction": float(info["truth"]["tiles_visited"]) / len(env.car_racing.track)})
    env.close()
    return navigation._drive_summary(drives)


@pytest.mark.slow
def test_run_without_teaching_drives_the_recording_trained_drivers():
    """teach_rounds = 0 is the closed loop of the agent and peers trained on the recording alone, no teaching entry."""
    config = replace(TINY, literal=True, n_drive_tracks=2, drive_steps=30)
    result = navigation.run(config)
    tracks = navigation._load(config, lambda description: None)
    agents = navigation.train_agents(tracks, config)
    unseen = navigation.unseen_tracks(config)
    closed = result.metrics["closed_loop"]
    assert "teaching" not in result.metrics
    assert closed["agent"] == _closed_loop_written_out(agents["LBIHDR"], unseen, config)
    assert closed["agent_literal"] == _closed_loop_written_out(agents["LBIHDR, literal"], unseen, config)
    assert closed["teacher"] == _closed_loop_written_out(None, unseen, config)
    assert closed["peers"] == navigation._drive_peers(tracks, unseen, config, lambda description: None)


def test_cli_drive_with_teaching_end_to_end(tmp_path):
    """One round on one short track: the agent drives the unseen track after it, the peers fit on the aggregate."""
    out = tmp_path / "drive"
    result = CliRunner().invoke(app, [
        "navigation", "drive", "--out", str(out), "--tracks", "2", "--steps", "12", "--drive-tracks", "1",
        "--drive-steps", "5", "--covert-epochs", "1", "--no-cnn", "--no-literal", "--teach-rounds", "1",
        "--teach-tracks", "1", "--teach-steps", "8", "--teach-off-road", "keep"])
    assert result.exit_code == 0, result.output
    metrics = json.loads((out / "metrics.json").read_text())
    teaching, closed = metrics["teaching"], metrics["closed_loop"]
    assert metrics["config"]["teach_rounds"] == 1 and len(teaching["curve"]) == 2
    assert metrics["config"]["teach_off_road"] == "keep" and teaching["rounds"][0]["frames"] == 8
    (drive,) = teaching["rounds"][0]["drives"]
    assert drive["dropped"] == 0 and f"| {drive['off_road']} (0) |" in (out / "report.md").read_text()
    assert closed["agent"]["drives"] == teaching["curve"][-1]["drives"]  # the last point is the taught agent's drive
    assert teaching["tracks"] == navigation.teaching_tracks(navigation.Config(**metrics["config"]))
    assert {"teaching_curve.png", "report.md", "agent.safetensors"} <= {path.name for path in out.iterdir()}
    assert metrics["config"]["speed_control"] == "cornering" and "speed control (cornering:" in (out / "report.md").read_text()


def test_pooled_closed_loop_over_seeds():
    """Each seed's unseen tracks pooled: every track once, mean, std and the worst of their rewards."""
    loops = [{"closed_loop": {
        "agent": navigation._drive_summary([{"track_seed": 10 * s + t, "reward": r, "steps": 5, "tiles_fraction": 0.1}
                                            for t, r in enumerate(rewards)]),
        "teacher": navigation._drive_summary([{"track_seed": 10 * s + t, "reward": 9.0, "steps": 5, "tiles_fraction": 0.2}
                                              for t in range(len(rewards))]),
        "peers": {"CNN (ALVINN-style)": {"status": "skipped: no torch"}}}}
        for s, rewards in enumerate([[1.0, 3.0], [-2.0, 6.0]])]
    pooled = navigation._drives_over_seeds([4, 7], loops)
    assert set(pooled["drivers"]) == {"agent", "teacher"} and pooled["n_tracks"] == 4
    agent = pooled["drivers"]["agent"]
    assert agent["mean_reward"] == 2.0 and agent["std_reward"] == pytest.approx(np.std([1, 3, -2, 6]))
    assert agent["worst"] == {"seed": 7, "track_seed": 10, "reward": -2.0, "steps": 5, "tiles_fraction": 0.1}
    assert [track["seed"] for track in agent["tracks"]] == [4, 4, 7, 7]
    assert "| 7, 10 | -2 (10%) | 9 (20%) |" in report._closed_loop_seeds_section(pooled)  # each track's row


@pytest.mark.slow
def test_cli_drive_over_seeds_pools_every_seeds_tracks(tmp_path):
    out = tmp_path / "seeds"
    result = CliRunner().invoke(app, [
        "navigation", "drive", "--out", str(out), "--tracks", "2", "--steps", "12", "--drive-tracks", "2",
        "--drive-steps", "5", "--covert-epochs", "1", "--no-cnn", "--no-literal", "--seeds", "3,4"])
    assert result.exit_code == 0, result.output
    metrics = json.loads((out / "metrics.json").read_text())
    pooled = metrics["closed_loop_seeds"]
    assert pooled["seeds"] == [3, 4] and pooled["n_tracks"] == 4
    seed_4 = navigation.unseen_tracks(navigation.Config(**{**metrics["config"], "seed": 4}))
    assert [t["track_seed"] for t in pooled["drivers"]["agent"]["tracks"]] == navigation.unseen_tracks(
        navigation.Config(**metrics["config"])) + seed_4
    # Each seed's metrics are kept as it finishes, and the pooled ones before the agent file is read back.
    for seed, tracks in ((3, pooled["drivers"]["agent"]["tracks"][:2]), (4, pooled["drivers"]["agent"]["tracks"][2:])):
        own = json.loads((out / f"seed_{seed}.json").read_text())
        assert own["config"]["seed"] == seed
        assert [d["reward"] for d in own["closed_loop"]["agent"]["drives"]] == [t["reward"] for t in tracks]
    assert json.loads((out / "seeds.json").read_text())["closed_loop_seeds"] == pooled


@pytest.mark.parametrize("args, option", [
    (["--teach-rounds", "-1"], "--teach-rounds"),
    (["--teach-rounds", "two"], "--teach-rounds"),
    (["--teach-beta", "1.5"], "--teach-beta"),
    (["--teach-tracks", "0"], "--teach-tracks"),
    (["--teach-rounds", "1", "--workers", "2"], "--teach-rounds"),
    (["--seeds", "1,1"], "--seeds"),
    (["--teach-heading", "batch"], "--teach-heading"),
])
def test_bad_teaching_option_exits_2_with_one_line_before_any_work(tmp_path, args, option):
    start = time.perf_counter()
    result = CliRunner().invoke(app, ["navigation", "drive", "--out", str(tmp_path / "out"), *args])
    assert time.perf_counter() - start < 20, "the command worked before it checked its options"
    assert result.exit_code == 2, result.output
    lines = [line for line in result.output.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith(f"Error: {option}: "), result.output
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("changes, message", [
    ({"teach_rounds": -1}, "teach_rounds must be an int >= 0"),
    ({"teach_beta": 2.0}, r"teach_beta must be a number in \[0, 1\]"),
    ({"teach_rounds": 1, "n_drive_tracks": 0}, "n_drive_tracks must be > 0"),
    ({"teach_heading": "batch"}, "teach_heading must be"),
])
def test_bad_teaching_config_raises_before_any_work(changes, message):
    with pytest.raises(ValueError, match=message):
        navigation.run(replace(TINY, **changes))
