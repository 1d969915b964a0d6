"""The Where-What workspace of the teaching interface: train as a job, the three attention modes, uploads, state."""

import io
import shutil
import struct
import threading
import time
import zlib

import numpy as np
import pytest

pytest.importorskip("fastapi")
from fastapi.testclient import TestClient  # noqa: E402

from cortexdev.teach import create_app  # noqa: E402
from cortexdev.teach.workspace import MAX_UPLOAD_BYTES, MAX_UPLOAD_PIXELS  # noqa: E402


def client(state_dir) -> TestClient:
    return TestClient(create_app(state_dir, workspaces=("wwn",)))


def wait(api: TestClient, timeout: float = 120.0) -> dict:
    deadline = time.time() + timeout
    while (job := api.get("/api/wwn/job").json())["state"] == "running":
        assert time.time() < deadline, job
        time.sleep(0.05)
    return job


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """A state folder whose network trained one epoch of the paper task through the API, and that job."""
    folder = tmp_path_factory.mktemp("wwn-trained")
    api = client(folder)
    started = api.post("/api/wwn/train", json={"epochs": 1})
    assert started.status_code == 200, started.text
    return folder, wait(api)


@pytest.fixture
def state(trained, tmp_path):
    """A copy of the trained state folder for one test."""
    folder = tmp_path / "state"
    shutil.copytree(trained[0], folder)
    return folder


def png(array: np.ndarray) -> bytes:
    from PIL import Image

    buffer = io.BytesIO()
    Image.fromarray(array).save(buffer, format="PNG")
    return buffer.getvalue()


def attend(api, **query) -> dict:
    response = api.post("/api/wwn/attend", json=query)
    assert response.status_code == 200, response.text
    return response.json()


def test_training_is_a_job_that_tests_the_network_and_the_state_survives_a_restart(trained, state):
    _, job = trained
    assert job["state"] == "done" and job["done"] == job["total"] == 2000
    assert job["result"]["epochs"] == 1
    scores = job["result"]["scores"]
    assert scores["free"]["recognition"] > 0.6  # one epoch; chance is 20 %
    api = client(state)
    before = api.get("/api/wwn/state").json()
    assert before["trained"] and before["epochs_trained"] == 1.0 and before["scores"] == scores
    queries = [{"stimulus": 3}, {"stimulus": 3, "mode": "position", "click": [5.0, 30.0]},
               {"stimulus": 3, "mode": "type", "type": 4}]
    answers = [attend(api, **query) for query in queries]
    restarted = client(state)
    assert restarted.get("/api/wwn/state").json() == before
    assert [attend(restarted, **query) | {"seconds": 0} for query in queries] == [a | {"seconds": 0} for a in answers]


def test_the_three_modes_answer_with_the_attended_location_and_the_maps(state):
    api = client(state)
    free = attend(api, stimulus=7)
    assert free["mode"] == "free" and free["given"] == {}
    assert len(free["v2_winner"]["weights"]) == 21 and len(free["v2_winner"]["weights"][0]) == 21
    for name in ("v2", "pp", "pm"):  # the positions' grid, and PP's
        assert np.shape(free["maps"][name]) == (20, 20), name
    assert np.shape(free["maps"]["it"]) == (40, 40)  # IT's grid (it_grid)
    assert len(free["maps"]["tm"]) == 5
    row, col = free["attended"]["position"]
    assert free["attended"]["box"] == [row, col, row + 21, col + 21]
    assert free["type"] == int(np.argmax(free["maps"]["tm"]))  # TM's answer is its top-1
    # Position given: wherever the teacher clicks, the network attends the nearest position.
    for x, y in ((10.5, 10.5), (29.5, 29.5), (0.0, 40.0), (17.2, 24.9), (40.0, 0.0)):
        answer = attend(api, stimulus=7, mode="position", click=[x, y])
        nearest = [int(np.clip(np.floor(v - 10.5 + 0.5), 0, 19)) for v in (y, x)]
        assert answer["given"]["position"] == nearest
        assert answer["attended"]["position"] == nearest
        assert int(np.argmax(answer["maps"]["pm"])) == nearest[0] * 20 + nearest[1]
    # Type given: the network looks for that type.
    for t in range(5):
        answer = attend(api, stimulus=7, mode="type", type=t)
        assert answer["type"] == t and answer["given"]["type_name"] == answer["type_name"]


def test_bad_queries_are_4xx_with_a_message(state, tmp_path):
    untrained = client(tmp_path / "empty")
    response = untrained.post("/api/wwn/attend", json={})
    assert response.status_code == 400 and "not trained" in response.json()["detail"]
    api = client(state)
    for query, status in [
        ({"stimulus": 2000}, 404), ({"stimulus": -1}, 404), ({"image": "upload"}, 404),
        ({"mode": "position"}, 400), ({"mode": "position", "click": [41, 3]}, 400),
        ({"mode": "position", "click": [3]}, 422), ({"mode": "type"}, 400), ({"mode": "type", "type": 5}, 400),
        ({"mode": "free", "type": 1}, 400), ({"mode": "where"}, 422), ({"image": "../network"}, 422),
    ]:
        response = api.post("/api/wwn/attend", json=query)
        assert response.status_code == status, (query, response.text)
        assert response.json()["detail"]
    assert api.get("/api/wwn/stimuli/2000/image.png").status_code == 404
    assert api.post("/api/wwn/train", json={"epochs": 0}).status_code == 422
    assert api.get("/api/wwn/stimuli/12").json()["truth"]["type_name"] in api.get("/api/wwn/state").json()["types"]


def test_training_can_be_cancelled_and_a_cancel_changes_nothing(state):
    api = client(state)
    saved = (state / "wwn" / "network.safetensors").read_bytes()
    assert api.post("/api/wwn/train", json={"epochs": 3}).status_code == 200
    api.post("/api/wwn/job/cancel")
    job = wait(api)
    assert job["state"] == "cancelled" and job["done"] < job["total"]
    assert (state / "wwn" / "network.safetensors").read_bytes() == saved
    assert api.get("/api/wwn/state").json()["epochs_trained"] == 1.0


def test_two_train_calls_at_once_start_one_job(state):
    api = client(state)
    barrier = threading.Barrier(2)
    statuses = []

    def train():
        barrier.wait()
        statuses.append(api.post("/api/wwn/train", json={"epochs": 1}).status_code)

    threads = [threading.Thread(target=train) for _ in range(2)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    assert sorted(statuses) == [200, 409]
    assert api.post("/api/wwn/upload", content=png(np.zeros((8, 8), np.uint8))).status_code == 409  # a write, refused
    assert attend(api, stimulus=0)["mode"] == "free"  # reads are served while it trains
    api.post("/api/wwn/job/cancel")
    assert wait(api)["state"] == "cancelled"


def _png_header_claiming(width: int, height: int) -> bytes:
    """A PNG whose header claims width × height pixels (the data is one pixel's)."""
    data = bytearray(png(np.zeros((1, 1), np.uint8)))
    ihdr = struct.pack(">II", width, height) + data[24:29]
    data[16:29] = ihdr
    data[29:33] = struct.pack(">I", zlib.crc32(b"IHDR" + ihdr))
    return bytes(data)


def test_uploads_are_limited_and_a_refused_one_changes_nothing(state):
    from PIL import Image

    api = client(state)
    rng = np.random.default_rng(0)
    photo = (rng.random((60, 90)) * 255).astype(np.uint8)
    response = api.post("/api/wwn/upload", content=png(photo), headers={"Content-Type": "image/png"})
    assert response.status_code == 200, response.text
    assert response.json() == {"width": 90, "height": 60, "cropped": 60, "size": 40}
    shown = api.get("/api/wwn/upload/image.png")
    assert Image.open(io.BytesIO(shown.content)).size == (40, 40)
    answer = attend(api, image="upload", mode="position", click=[20.0, 20.0])
    assert answer["attended"]["position"] == [10, 10] and answer["truth"] is None

    ppm = io.BytesIO()
    Image.fromarray(photo).save(ppm, format="PPM")  # Pillow reads it, the workspace does not take it
    for body, headers, status in [
        (b"\0" * (MAX_UPLOAD_BYTES + 1), {}, 400),
        (_png_header_claiming(4097, 4097), {}, 400),
        (b"this is not an image", {}, 400),
        (ppm.getvalue(), {}, 400),
        (png(photo), {"Content-Type": "text/plain"}, 415),
        (b"", {}, 400),
    ]:
        assert 4097 * 4097 > MAX_UPLOAD_PIXELS
        response = api.post("/api/wwn/upload", content=body, headers=headers)
        assert response.status_code == status, (body[:20], response.text)
        assert response.json()["detail"]
        assert api.get("/api/wwn/upload/image.png").content == shown.content
    # The upload is state: a restart shows it and answers on it as before.
    restarted = client(state)
    assert restarted.get("/api/wwn/upload/image.png").content == shown.content
    again = attend(restarted, image="upload", mode="position", click=[20.0, 20.0])
    assert again | {"seconds": 0} == answer | {"seconds": 0}


def test_a_teacher_clicks_a_position_and_the_attended_location_moves_there(state, chromium, live_server, screenshots):
    url = live_server(create_app(state, workspaces=("wwn",)))
    page = chromium.new_page(viewport={"width": 1400, "height": 1000})
    try:
        page.goto(url)
        page.click("button[data-tab=wwn]")
        page.wait_for_selector("#wwn-attended[data-position]")  # free viewing of the first stimulus
        page.fill("#wwn-stimulus", "7")
        page.press("#wwn-stimulus", "Enter")
        page.wait_for_selector("#wwn-attended[data-stimulus='7']")
        canvas = page.locator("#wwn-canvas")
        box = canvas.bounding_box()
        scale = box["width"] / 40
        for row, col in ((2, 15), (17, 4)):
            # The centre of the window at (row, col) is 10.5 px below and right of its corner.
            canvas.click(position={"x": (col + 10.5) * scale, "y": (row + 10.5) * scale})
            page.wait_for_selector(f"#wwn-attended[data-position='{row},{col}'][data-mode='position']")
        assert "Position given (17, 4)" in page.text_content("#wwn-result")
        assert page.locator("#wwn-maps canvas").count() == 6
        screenshots(page, "position-given")
    finally:
        page.close()
