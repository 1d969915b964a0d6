"""The teaching interface's server and its pathway workspace (issue 18): API, security, state, browser.

API tests go through FastAPI's test client; the browser test drives Debian's
Chromium with Playwright against a live server (``conftest.py``).
"""

import io
import json
import threading

import numpy as np
import pytest

pytest.importorskip("fastapi")
pytest.importorskip("httpx")

from fastapi.testclient import TestClient  # noqa: E402

from cortexdev.data.fashion import FASHION_MNIST_DIR  # noqa: E402
from cortexdev.teach import create_app, server  # noqa: E402
from cortexdev.teach import workspace as teach_workspace  # noqa: E402
from cortexdev.teach.pathway import PathwayWorkspace, SceneChoice  # noqa: E402

SMALL = {"pathway": {"scenes": SceneChoice(n_environments=1, sequences_per_environment=3)}}
needs_scenes = pytest.mark.skipif(not FASHION_MNIST_DIR.is_dir(), reason="the scene simulator needs dataset-fashion-mnist")


def client(path, **kwargs) -> TestClient:
    return TestClient(create_app(path, workspaces=("pathway",), options=SMALL, **kwargs))


def png(shape=(60, 80), seed=0) -> bytes:
    from PIL import Image

    buffer = io.BytesIO()
    pixels = (np.random.default_rng(seed).random(shape) * 255).astype(np.uint8)
    Image.fromarray(pixels).save(buffer, "PNG")
    return buffer.getvalue()


def network_arrays(net) -> dict:
    return {name: value.copy() for layer in (net.layer2_, net.layer3_) for name, value in vars(layer).items()
            if isinstance(value, np.ndarray)}


def assert_same_network(a, b):
    assert a.classes_.tolist() == b.classes_.tolist()
    left, right = network_arrays(a), network_arrays(b)
    assert left.keys() == right.keys()
    for name in left:
        np.testing.assert_array_equal(left[name], right[name], err_msg=name)


def state_files(path) -> dict:
    return {p.name: p.read_bytes() for p in (path / "pathway").iterdir() if p.is_file()}


# -- the server: token, static files, errors ------------------------------------------------------------


def test_token_is_required_on_every_request_and_a_cookie_carries_it(tmp_path):
    c = client(tmp_path, token="s3cret-token")
    for url in ("/", "/static/teach.js", "/api/workspaces", "/api/pathway/job"):
        assert c.get(url).status_code == 401, url
    assert c.get("/api/workspaces", headers={"X-Teach-Token": "wrong-token"}).status_code == 401
    assert c.get("/api/workspaces", headers={"Authorization": "Bearer s3cret-token"}).json() == {"workspaces": ["pathway"]}
    assert c.post("/api/pathway/label", json={"frame": 0, "window": 0, "label": "x"}).status_code == 401
    page = c.get("/?token=s3cret-token")  # the address the server prints
    assert page.status_code == 200 and "cortexdev teach" in page.text
    assert c.get("/api/workspaces").status_code == 200  # the cookie set by the page now carries it
    assert TestClient(c.app).get("/api/workspaces").status_code == 401  # a client without the cookie does not get in


def test_serve_generates_a_token_for_a_host_other_than_loopback(tmp_path, monkeypatch):
    uvicorn = pytest.importorskip("uvicorn")
    seen = {}
    monkeypatch.setattr(uvicorn, "run", lambda app, **kwargs: seen.update(app=app, **kwargs))
    monkeypatch.setattr(server, "create_app", lambda state_dir, token=None, **kw: seen.update(token=token) or "app")
    lines = []
    server.serve(host="0.0.0.0", port=8123, state_dir=tmp_path, echo=lines.append)
    assert seen["host"] == "0.0.0.0" and seen["port"] == 8123 and len(seen["token"]) >= 24
    assert f"?token={seen['token']}" in lines[0]
    server.serve(host="127.0.0.1", port=8124, state_dir=tmp_path, echo=lines.append)
    assert seen["token"] is None and "?token=" not in lines[1]
    with pytest.raises(ValueError, match="at least 8"):
        create_app(tmp_path, token="short", workspaces=())


def test_static_files_are_a_fixed_list_and_paths_never_reach_the_file_system(tmp_path):
    c = client(tmp_path)
    assert c.get("/static/pathway.js").headers["content-type"].startswith("text/javascript")
    for url in ("/static/server.py", "/static/..%2Fserver.py", "/static/../server.py", "/static/%2e%2e/%2e%2e/pyproject.toml",
                "/api/pathway/frames/..%2F..%2Fetc/image.png"):
        response = c.get(url)
        assert response.status_code in (404, 422), url
        assert b"import" not in response.content


def test_unknown_workspace_and_bad_options_are_refused(tmp_path):
    with pytest.raises(ValueError, match="unknown workspaces"):
        create_app(tmp_path, workspaces=("pathway", "nope"))
    with pytest.raises(ValueError, match="unknown workspaces"):
        create_app(tmp_path, workspaces=("pathway",), options={"other": {}})


def test_decode_image_limits_and_formats(monkeypatch):
    grey = teach_workspace.decode_image(png((30, 40)))
    assert grey.shape == (30, 40) and 0.0 <= grey.min() and grey.max() <= 1.0
    with pytest.raises(ValueError, match="empty"):
        teach_workspace.decode_image(b"")
    with pytest.raises(ValueError, match="not an image"):
        teach_workspace.decode_image(b"GIF89a but not really" * 10)
    with pytest.raises(ValueError, match="pixels"):
        teach_workspace.decode_image(png((30, 40)), max_pixels=1000)
    with pytest.raises(ValueError, match="bytes"):
        teach_workspace.decode_image(png((30, 40)), max_bytes=100)
    from PIL import Image

    buffer = io.BytesIO()
    Image.new("L", (20, 20)).save(buffer, "PPM")  # a format Pillow reads, but not one of the upload formats
    with pytest.raises(ValueError, match="PPM"):
        teach_workspace.decode_image(buffer.getvalue())
    with pytest.raises(TypeError):
        teach_workspace.decode_image("a string")


# -- the pathway workspace ------------------------------------------------------------------------------


@needs_scenes
def test_label_learns_at_once_new_labels_add_classes_and_test_shows_them(tmp_path):
    c = client(tmp_path)
    state = c.get("/api/pathway/state").json()
    assert state["n_frames"] == state["n_scene_frames"] > 10 and state["classes"] == []
    first = c.get("/api/pathway/frames/0").json()
    assert first["windows"] and first["windows"][0]["truth"] in ("vehicle", "other object")
    assert c.get("/api/pathway/frames/0/image.png").content[:8] == b"\x89PNG\r\n\x1a\n"
    a = c.post("/api/pathway/label", json={"frame": 0, "window": 0, "label": "car"}).json()
    assert a["classes"] == ["car"] and a["before"] is None
    far = state["n_frames"] - 1
    b = c.post("/api/pathway/label", json={"frame": far, "window": 0, "label": "pedestrian"}).json()
    assert b["classes"] == ["car", "pedestrian"] and b["before"]["predicted"] == "car"  # one class known then
    for index, label in ((0, "car"), (far, "pedestrian")):
        tested = c.post(f"/api/pathway/test/{index}").json()
        window = tested["frame"]["windows"][0]
        assert window["label"] == label and window["predicted"] == label and 0.5 < window["confidence"] <= 1.0
    accuracy = c.get("/api/pathway/state").json()["accuracy"]
    assert accuracy["per_class"] == {"car": {"labelled": 1, "correct": 1, "accuracy": 1.0},
                                     "pedestrian": {"labelled": 1, "correct": 1, "accuracy": 1.0}}
    assert accuracy["before_learning"] == {"car": {"answered": 0, "correct": 0, "accuracy": None}} or \
        accuracy["before_learning"] == {}


@needs_scenes
def test_bad_requests_are_4xx_with_a_message_and_change_nothing(tmp_path):
    c = client(tmp_path)
    c.post("/api/pathway/label", json={"frame": 0, "window": 0, "label": "car"})
    workspace = c.app.state.workspaces["pathway"]
    workspace.checkpoint()
    before_files, before_net = state_files(tmp_path), network_arrays(workspace.net)
    bad = [
        ({"frame": 10**6, "window": 0, "label": "car"}, 404, "no frame"),
        ({"frame": 0, "window": 7, "label": "car"}, 404, "no window"),
        ({"frame": 0, "window": 0, "label": "   "}, 400, "printable"),
        ({"frame": 0, "window": 0, "label": "x" * 41}, 422, "label"),
        ({"frame": 0, "window": 0, "label": 3}, 422, "label"),
        ({"frame": 0}, 422, "window"),
        ({"frame": "zero", "window": 0, "label": "car"}, 422, "frame"),
    ]
    for body, status, words in bad:
        response = c.post("/api/pathway/label", json=body)
        assert response.status_code == status, (body, response.text)
        assert words in response.json()["detail"]
    assert c.post("/api/pathway/label", content=b"{not json", headers={"Content-Type": "application/json"}).status_code == 422
    assert c.post("/api/pathway/frames/0/windows", json={"box": [0, 500, 0, 10]}).status_code == 400
    assert c.post("/api/pathway/frames/0/windows", json={"box": [1, 2]}).status_code == 422
    assert c.post("/api/pathway/train", json={"epochs": 0}).status_code == 422
    assert c.post("/api/pathway/test/99999").status_code == 404
    assert c.get("/api/pathway/frames/0/windows/9.png").status_code == 404
    assert state_files(tmp_path) == before_files
    after = network_arrays(workspace.net)
    assert all(np.array_equal(before_net[k], after[k]) for k in before_net)
    assert c.get("/api/workspaces").status_code == 200  # the server is still up


@needs_scenes
def test_uploads_become_frames_named_by_content_within_the_limits(tmp_path, monkeypatch):
    c = client(tmp_path)
    n = c.get("/api/pathway/state").json()["n_frames"]
    frame = c.post("/api/pathway/upload", content=png((90, 120)), headers={"Content-Type": "image/png"}).json()
    assert frame["index"] == n and frame["source"] == "upload" and frame["windows"] == []
    stored = list((tmp_path / "pathway" / "uploads").iterdir())
    assert len(stored) == 1 and stored[0].name.endswith(".png") and len(stored[0].name) == 24
    drawn = c.post(f"/api/pathway/frames/{n}/windows", json={"box": [10, 70, 20, 100]}).json()
    assert drawn["windows"][0]["box"] == [10, 70, 20, 100]
    assert c.post("/api/pathway/label", json={"frame": n, "window": 0, "label": "my thing"}).json()["classes"] == ["my thing"]
    before = state_files(tmp_path)
    refused = [
        (b"this is not an image", {"Content-Type": "image/png"}, 400, "not an image"),
        (png((30, 30)), {"Content-Type": "text/html"}, 415, "Content-Type"),
        (b"", {"Content-Type": "image/png"}, 400, "empty"),
    ]
    for data, headers, status, words in refused:
        response = c.post("/api/pathway/upload", content=data, headers=headers)
        assert response.status_code == status and words in response.json()["detail"], response.text
    monkeypatch.setattr(teach_workspace, "MAX_UPLOAD_BYTES", 500)
    response = c.post("/api/pathway/upload", content=png((60, 60)), headers={"Content-Type": "image/png"})
    assert response.status_code == 400 and "bytes" in response.json()["detail"]
    monkeypatch.setattr(teach_workspace, "MAX_UPLOAD_BYTES", 8 << 20)
    monkeypatch.setattr(teach_workspace, "MAX_UPLOAD_PIXELS", 1000)
    response = c.post("/api/pathway/upload", content=png((60, 60)), headers={"Content-Type": "image/png"})
    assert response.status_code == 400 and "pixels" in response.json()["detail"]
    assert state_files(tmp_path) == before and len(list((tmp_path / "pathway" / "uploads").iterdir())) == 1


@needs_scenes
def test_state_survives_a_restart_and_a_kill_loses_no_finished_step(tmp_path, monkeypatch):
    c = client(tmp_path)
    steps = [(0, "car"), (5, "tree"), (9, "car")]
    c.post("/api/pathway/label", json={"frame": steps[0][0], "window": 0, "label": steps[0][1]})
    workspace = c.app.state.workspaces["pathway"]
    workspace.checkpoint()  # the network after one step is on disk ...
    monkeypatch.setattr(PathwayWorkspace, "_schedule_checkpoint", lambda self, delay=2.0: None)
    for index, label in steps[1:]:  # ... the next two steps only in the log: as if killed before the checkpoint
        c.post("/api/pathway/label", json={"frame": index, "window": 0, "label": label})
    names = sorted(p.name for p in (tmp_path / "pathway").iterdir())
    assert names == ["net_g0_1.safetensors", "teach.json"]
    monkeypatch.undo()
    restarted = client(tmp_path).app.state.workspaces["pathway"]
    assert [e["label"] for e in restarted.labels] == ["car", "tree", "car"]
    assert_same_network(restarted.net, workspace.net)  # the log after the checkpoint was learned again
    fresh = client(tmp_path / "other").app.state.workspaces["pathway"]
    for index, label in steps:
        fresh.teach(index, 0, label)
    assert_same_network(restarted.net, fresh.net)
    # a damaged network file is set aside, and the log rebuilds the network
    for path in (tmp_path / "pathway").glob("net_g*.safetensors"):
        path.write_bytes(b"garbage")
    again = client(tmp_path).app.state.workspaces["pathway"]
    assert_same_network(again.net, fresh.net)
    assert any(p.name.endswith(".bad") for p in (tmp_path / "pathway").iterdir())


@needs_scenes
def test_concurrent_requests_are_served_one_at_a_time(tmp_path):
    c = client(tmp_path)
    n = c.get("/api/pathway/state").json()["n_frames"]
    frames = list(range(0, n, max(1, n // 8)))[:8]
    barrier = threading.Barrier(len(frames))
    results = {}

    def label(index):
        barrier.wait()
        results[index] = c.post("/api/pathway/label", json={"frame": index, "window": 0, "label": f"c{index % 3}"}).status_code

    threads = [threading.Thread(target=label, args=(i,)) for i in frames]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    assert set(results.values()) == {200}
    workspace = c.app.state.workspaces["pathway"]
    assert sorted(entry[0] for entry in workspace.log) == sorted(frames)
    serial = client(tmp_path / "serial").app.state.workspaces["pathway"]
    for index, window, label in workspace.log:  # the order the lock served them in
        serial.teach(index, window, label)
    assert_same_network(workspace.net, serial.net)
    # two train calls at once: one job runs, the other is told the workspace is busy
    barrier = threading.Barrier(2)
    codes = []

    def train():
        barrier.wait()
        codes.append(c.post("/api/pathway/train", json={"epochs": 20}).status_code)

    threads = [threading.Thread(target=train) for _ in range(2)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    assert sorted(codes) == [200, 409]
    busy = c.post("/api/pathway/label", json={"frame": 0, "window": 0, "label": "x"})
    assert busy.status_code == 409 or c.get("/api/pathway/job").json()["state"] == "done"
    workspace.job.thread.join(timeout=60)


@needs_scenes
def test_train_relearns_the_labels_and_a_cancelled_job_keeps_the_network(tmp_path):
    c = client(tmp_path)
    for index, label in ((0, "car"), (4, "tree"), (8, "car"), (12, "tree")):
        c.post("/api/pathway/label", json={"frame": index, "window": 0, "label": label})
    workspace = c.app.state.workspaces["pathway"]
    taught = network_arrays(workspace.net)
    job = c.post("/api/pathway/train", json={"epochs": 2}).json()
    assert job["state"] == "running" and job["total"] == 8
    workspace.job.thread.join(timeout=60)
    done = c.get("/api/pathway/job").json()
    assert done["state"] == "done" and done["done"] == 8
    trained = workspace.net
    reference = client(tmp_path / "ref").app.state.workspaces["pathway"]._network()
    X = np.array([workspace.window(e["frame"], 0).ravel() for e in workspace.labels])
    y = np.array([e["label"] for e in workspace.labels])
    for _ in range(2):
        reference.partial_fit(X, y, classes=np.unique(y))
    assert_same_network(trained, reference)
    assert not all(np.array_equal(taught[k], network_arrays(trained)[k]) for k in taught)
    # a job cancelled at once leaves the network it had
    workspace.start_job("train", 10**6, lambda job: [job.step() for _ in iter(int, 1)])
    assert c.post("/api/pathway/job/cancel").json()["kind"] == "train"
    workspace.job.thread.join(timeout=10)
    assert c.get("/api/pathway/job").json()["state"] == "cancelled"
    assert workspace.net is trained


# -- the page, in Chromium -----------------------------------------------------------------------------


@needs_scenes
def test_browser_label_two_windows_train_then_test_shows_the_taught_label(tmp_path, chromium, live_server, screenshots):
    url = live_server(create_app(tmp_path, workspaces=("pathway",), options=SMALL))
    page = chromium.new_page(viewport={"width": 1300, "height": 850})
    errors = []
    page.on("pageerror", lambda error: errors.append(str(error)))
    page.goto(url + "/")
    page.wait_for_function("document.getElementById('message').textContent === 'ready'", timeout=60_000)
    page.fill("#pw-label", "car")
    page.click("#pw-teach")
    page.wait_for_selector("#pw-windows li:has-text('label: car')")
    page.fill("#pw-goto", "6")
    page.press("#pw-goto", "Enter")
    page.wait_for_selector("#pw-where:has-text('frame 6 ')")
    page.fill("#pw-label", "tree")
    page.click("#pw-teach")
    page.wait_for_selector("#pw-windows li:has-text('label: tree')")
    page.click("#pw-train")
    page.wait_for_selector("#message:has-text('training done')", timeout=30_000)
    page.click("#pw-test")
    page.wait_for_selector("#pw-windows li:has-text('predicted: tree')")
    screenshots(page, "tested-tree")
    page.fill("#pw-goto", "0")
    page.press("#pw-goto", "Enter")
    page.wait_for_selector("#pw-where:has-text('frame 0 ')")
    page.click("#pw-test")
    page.wait_for_selector("#pw-windows li:has-text('predicted: car')")
    assert page.inner_text("#pw-accuracy tr[data-class='car'] td:nth-child(2)") == "1"
    screenshots(page, "tested-car")
    assert errors == []
    page.close()
    saved = json.loads((tmp_path / "pathway" / "teach.json").read_text())
    assert [e["label"] for e in saved["labels"]] == ["car", "tree"]


def test_a_folder_of_the_teachers_images_is_stepped_through_in_name_order(tmp_path):
    folder = tmp_path / "mine"
    folder.mkdir()
    for name, seed in (("b.png", 1), ("a.png", 0), ("c.png", 2)):
        (folder / name).write_bytes(png((50 + 10 * seed, 70), seed=seed))
    (folder / "notes.txt").write_text("not a frame")
    (folder / "d.png").write_bytes(b"not a png")
    options = {"pathway": {"images": folder}}
    c = TestClient(create_app(tmp_path / "state", workspaces=("pathway",), options=options))
    state = c.get("/api/pathway/state").json()
    assert state["n_frames"] == 4 and state["n_scene_frames"] == 0 and "d.png" in state["notice"]
    heights = [c.get(f"/api/pathway/frames/{i}").json()["height"] for i in range(3)]
    assert heights == [50, 60, 70]  # a, b, c
    c.post("/api/pathway/frames/1/windows", json={"box": [5, 45, 5, 60]})
    assert c.post("/api/pathway/label", json={"frame": 1, "window": 0, "label": "mug"}).json()["classes"] == ["mug"]
    again = TestClient(create_app(tmp_path / "state", workspaces=("pathway",), options=options))
    assert [e["label"] for e in again.app.state.workspaces["pathway"].labels] == ["mug"]
    (folder / "e.png").write_bytes(png((40, 40)))  # another folder: the labels of the old one no longer apply
    other = TestClient(create_app(tmp_path / "state", workspaces=("pathway",), options=options))
    workspace = other.app.state.workspaces["pathway"]
    assert workspace.labels == [] and workspace.net is None
    other.post("/api/pathway/frames/0/windows", json={"box": [5, 35, 5, 35]})
    other.post("/api/pathway/label", json={"frame": 0, "window": 0, "label": "cup"})
    workspace.checkpoint()  # a checkpoint of its own, not the old folder's network
    restarted = TestClient(create_app(tmp_path / "state", workspaces=("pathway",), options=options))
    assert restarted.app.state.workspaces["pathway"].net.classes_.tolist() == ["cup"]
    with pytest.raises(ValueError, match="no images"):
        create_app(tmp_path / "s2", workspaces=("pathway",), options={"pathway": {"images": tmp_path / "state"}})
