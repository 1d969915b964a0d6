"""The navigation workspace of the teaching interface (Fig. 2.12): frames, verdicts, headings, drives, state."""

import math
import threading
import time

import numpy as np
import pytest

pytest.importorskip("fastapi")
pytest.importorskip("gymnasium")
pytest.importorskip("Box2D")
pytest.importorskip("pygame")

from fastapi.testclient import TestClient  # noqa: E402

from cortexdev import io  # noqa: E402
from cortexdev.navigation.agent import NavigationAgent  # noqa: E402
from cortexdev.navigation.env import RoadEnv  # noqa: E402
from cortexdev.navigation.road import _to_frame, boundary_types  # noqa: E402
from cortexdev.teach.navigation import click_heading, heading_point  # noqa: E402
from cortexdev.teach.server import create_app  # noqa: E402

API = "/api/navigation"


def _client(folder):
    return TestClient(create_app(folder, workspaces=("navigation",)))


def _workspace(client):
    return client.app.state.workspaces["navigation"]


def _wait(client, timeout=60.0):
    deadline = time.time() + timeout
    while time.time() < deadline:
        job = client.get(f"{API}/job").json()
        if job["state"] != "running":
            return job
        time.sleep(0.05)
    raise AssertionError("the job did not end")


def test_steps_frames_and_the_agent_attends_to_each(tmp_path):
    client = _client(tmp_path)
    frame = client.get(f"{API}/frame").json()
    assert frame["t"] == 0 and frame["n_types"] == 5 and len(frame["windows"]) == 6
    for window in frame["windows"]:
        assert 0 <= window["action"] < 5 and len(window["q_values"]) == 5
        x0, _, width, _ = window["box"]
        assert window["attended_x"] == x0 + width / 5 * (window["action"] + 0.5)
    stepped = client.post(f"{API}/step", json={"frames": 3}).json()
    assert stepped["t"] == 3 and stepped["agent"]["frames_seen"] == frame["agent"]["frames_seen"] + 1
    image = client.get(f"{API}/frame.png")
    assert image.headers["content-type"] == "image/png"
    import io as bytes_io

    from PIL import Image

    assert Image.open(bytes_io.BytesIO(image.content)).size == (160, 80)
    client.post(f"{API}/reward", json={"window": 0, "reward": 1})
    fresh = client.post(f"{API}/reset").json()
    assert fresh["t"] == 0 and fresh["agent"]["frames_seen"] == 1 and fresh["agent"]["rewards"] == 0
    assert client.get(f"{API}/state").json()["totals"] == {"rewards": 0, "punishments": 0, "headings": 0}


def test_reward_and_punishment_change_the_matched_states_q_values(tmp_path):
    client = _client(tmp_path)
    frame = client.get(f"{API}/frame").json()
    rewarded = client.post(f"{API}/reward", json={"window": 0, "reward": 1, "t": frame["t"]}).json()
    action = rewarded["action"]
    assert rewarded["after"][action] > rewarded["before"][action]
    assert rewarded["frame"]["windows"][0]["q_values"] == rewarded["after"]
    punished = client.post(f"{API}/reward", json={"window": 4, "reward": -1}).json()
    assert punished["after"][punished["action"]] < punished["before"][punished["action"]]
    windows = punished["frame"]["windows"]
    for i in (1, 2, 3, 5):  # no verdict, no change
        assert windows[i]["q_values"] == frame["windows"][i]["q_values"]
    assert windows[0]["verdicts"] == [1] and windows[4]["verdicts"] == [-1]
    assert punished["frame"]["agent"]["rewards"] == 1 and punished["frame"]["agent"]["punishments"] == 1


def test_click_heading_is_the_ground_truths_geometry(tmp_path):
    """A click on the frame point of the teacher's target (the centreline 6 tiles ahead) gives the true heading."""
    from gymnasium.envs.box2d.car_racing import SCALE, ZOOM

    assert click_heading(80.0, 10.0) == 0.0
    assert click_heading(40.0, 40.0) > 0 > click_heading(120.0, 40.0)  # left is counter-clockwise, positive
    for heading in (-1.0, -0.2, 0.0, 0.3, 1.2):
        assert click_heading(*heading_point(heading)) == pytest.approx(heading, abs=1e-12)
    env = RoadEnv()
    try:
        env.reset(seed=5)
        for _ in range(15):
            _, _, _, _, info = env.step(np.array([0.3, 0.3, 0.0]))
        car = env.car_racing.car.hull
        track = np.asarray(env.car_racing.track)[:, 2:4]
        target = track[(int(info["truth"]["nearest_tile"]) + 6) % len(track)]
        column, row = _to_frame(target[None], np.array(car.position), float(car.angle), ZOOM * SCALE)[0]
        assert click_heading(column, row - 16) == pytest.approx(float(info["truth"]["heading"]), abs=1e-9)
    finally:
        env.close()


def test_a_clicked_heading_is_learned_by_the_overt_level(tmp_path):
    client = _client(tmp_path)
    assert client.get(f"{API}/frame").json()["driver"] == "teacher"
    x, y = heading_point(0.25)
    answer = client.post(f"{API}/heading", json={"x": x, "y": y}).json()
    assert answer["heading"] == pytest.approx(0.25)
    frame = answer["frame"]
    assert frame["heading"]["clicked"] == answer["heading"]
    assert frame["heading"]["agent"] == pytest.approx(answer["heading"])  # one prototype: it retrieves the click
    assert frame["driver"] == "agent" and frame["agent"]["heading_prototypes"] == 1


def test_bad_requests_are_4xx_and_change_nothing(tmp_path):
    client = _client(tmp_path)
    frame = client.get(f"{API}/frame").json()
    assert _workspace(client).flush()
    agent_file = tmp_path / "navigation" / "agent.safetensors"
    saved, record = agent_file.read_bytes(), (tmp_path / "navigation" / "teach.json").read_bytes()
    bad = [
        ("reward", {"window": 6, "reward": 1}, 404), ("reward", {"window": -1, "reward": 1}, 404),
        ("reward", {"window": 0, "reward": 0}, 400), ("reward", {"window": 0, "reward": 2}, 400),
        ("reward", {"window": 0, "reward": True}, 422), ("reward", {"window": 0, "reward": 0.5}, 422),
        ("reward", {"window": "left", "reward": 1}, 422), ("reward", {"window": 0}, 422),
        ("reward", {"window": 0, "reward": 1, "t": frame["t"] + 1}, 400),
        ("heading", {"x": 160, "y": 10}, 400), ("heading", {"x": -0.5, "y": 10}, 400),
        ("heading", {"x": 10, "y": 80}, 400), ("heading", {"x": "a", "y": 1}, 422),
        ("heading", {"x": 10, "y": 10, "t": 7}, 400),
        ("step", {"frames": 0}, 422), ("step", {"frames": 10_000}, 422), ("track", {"seed": -1}, 422),
        ("drive", {"steps": 0}, 422), ("drive", {"driver": "nobody"}, 422), ("drive", {"driver": "agent"}, 400),
    ]
    for route, body, status in bad:
        response = client.post(f"{API}/{route}", json=body)
        assert response.status_code == status, (route, body, response.text)
        assert response.json()["detail"]
    assert client.post(f"{API}/reward", content=b"{not json", headers={"content-type": "application/json"}).status_code == 422
    assert client.get(f"{API}/frame").json() == frame
    assert _workspace(client).flush()
    assert agent_file.read_bytes() == saved
    assert (tmp_path / "navigation" / "teach.json").read_bytes() == record


def test_the_agent_and_the_teachers_record_survive_a_restart(tmp_path):
    client = _client(tmp_path)
    client.post(f"{API}/track", json={"seed": 3})
    client.post(f"{API}/reward", json={"window": 2, "reward": 1})
    client.post(f"{API}/step", json={"frames": 2})
    client.post(f"{API}/reward", json={"window": 5, "reward": -1})
    client.post(f"{API}/heading", json={"x": 70.0, "y": 20.0})
    before = _workspace(client).agent
    state = client.get(f"{API}/state").json()
    # no flush and no close: as if the server were killed right after answering, the files hold every step
    again = _client(tmp_path)
    restored = again.get(f"{API}/state").json()
    assert restored["track_seed"] == 3 and restored["totals"] == {"rewards": 1, "punishments": 1, "headings": 1}
    assert restored["agent"] == state["agent"]
    agent = _workspace(again).agent
    for old, new in zip(before.motivation_, agent.motivation_):
        np.testing.assert_array_equal(old.q_values_, new.q_values_)
    record = _workspace(again).record
    assert [v["reward"] for v in record["verdicts"]] == [1, -1] and len(record["headings"]) == 1


def test_a_drive_streams_frames_and_can_be_cancelled(tmp_path):
    client = _client(tmp_path)
    start = client.get(f"{API}/frame").json()["t"]
    assert client.post(f"{API}/drive", json={"steps": 4}).json()["kind"] == "drive"
    stream = client.get(f"{API}/drive/stream")  # the test client reads the stream to its end: the drive's end
    assert stream.headers["content-type"].startswith("multipart/x-mixed-replace")
    assert stream.content.count(b"Content-Type: image/jpeg") >= 1 and b"\xff\xd8" in stream.content
    job = _wait(client)
    assert job["state"] == "done" and job["result"]["frames"] == 4 and job["result"]["driver"] == "teacher"
    assert client.get(f"{API}/frame").json()["t"] == start + 4

    client.post(f"{API}/heading", json={"x": 80.0, "y": 30.0})
    assert client.post(f"{API}/drive", json={"steps": 5000, "driver": "agent"}).status_code == 200
    assert client.post(f"{API}/reward", json={"window": 0, "reward": 1}).status_code == 409
    assert client.get(f"{API}/drive/latest.jpg").content[:2] == b"\xff\xd8"
    client.post(f"{API}/job/cancel")
    job = _wait(client)
    assert job["state"] == "cancelled" and job["result"]["driver"] == "agent" and job["result"]["frames"] < 5000
    assert client.post(f"{API}/reward", json={"window": 0, "reward": 1}).status_code == 200


def test_two_rewards_at_once_are_applied_one_after_the_other(tmp_path):
    client = _client(tmp_path)
    client.get(f"{API}/frame")
    workspace = _workspace(client)
    motivation = workspace.agent.motivation_[1]
    state, action = int(motivation.queue_[0]), int(workspace.actions[1])
    updates = motivation.action_updates_[state, action]
    barrier, answers = threading.Barrier(2), []

    def send():
        barrier.wait()
        answers.append(client.post(f"{API}/reward", json={"window": 1, "reward": 1}).status_code)

    threads = [threading.Thread(target=send) for _ in range(2)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    assert answers == [200, 200]
    agent = workspace.agent
    assert motivation.action_updates_[state, action] == updates + 2 and int(agent.covert_rewards_[0]) == 2
    agent._check_state()
    assert workspace.flush()
    loaded = io.load(tmp_path / "navigation" / "agent.safetensors")
    np.testing.assert_array_equal(loaded.motivation_[1].q_values_, motivation.q_values_)


def test_covert_act_and_reward_are_learn_covert_with_a_person_judging():
    """Judged by the ground truth, the person's two steps give the agent of learn_covert, bit for bit."""
    env = RoadEnv()
    try:
        observation, info = env.reset(seed=2)
        views, types = [], []
        for _ in range(4):
            views.append(observation["view"])
            types.append(boundary_types(info["truth"]["edge_x"], 5))
            observation, _, _, _, info = env.step(np.array([0.0, 0.5, 0.0]))
    finally:
        env.close()
    script = NavigationAgent(n_types=5, random_state=1)
    script.learn_covert(np.array(views), np.array(types))
    person = NavigationAgent(n_types=5, random_state=1)
    for view, truth in zip(views, types):
        actions = person.covert_act(view)
        for i, action in enumerate(actions):
            person.covert_reward(i, 1.0 if action == truth[i] else -1.0, int(action))
    for motivation in person.motivation_:
        motivation.end_episode()
    for a, b in zip(script.motivation_, person.motivation_):
        np.testing.assert_array_equal(a.q_values_, b.q_values_)
        np.testing.assert_array_equal(a.action_updates_, b.action_updates_)
    np.testing.assert_array_equal(script.covert_rewards_, person.covert_rewards_)
    assert script.n_frames_seen_ == person.n_frames_seen_
    with pytest.raises(ValueError, match="window"):
        person.covert_reward(6, 1.0, 0)
    with pytest.raises(ValueError, match="reward"):
        person.covert_reward(0, math.nan, 0)


def test_page_rewarding_a_window_changes_its_q_value(tmp_path, chromium, live_server, screenshots):
    base = live_server(create_app(tmp_path, workspaces=("navigation",)))
    page = chromium.new_page()
    try:
        page.goto(base + "/")
        page.click("button[data-tab=navigation]")
        row = page.locator("#nav-row-0")
        row.wait_for(timeout=60_000)
        before = row.inner_text()
        assert "1.00" not in before and "0.00" in before
        screenshots(page, "before")
        row.locator("button[data-reward='1']").click()
        page.wait_for_function("document.querySelector('#nav-row-0').innerText.includes('1.00')", timeout=30_000)
        assert "1.00" in page.locator("#nav-row-0").inner_text()
        assert "rewarded" in page.locator("#message").inner_text()
        screenshots(page, "rewarded")
    finally:
        page.close()
