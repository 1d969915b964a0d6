"""Fixtures shared by the test modules, and one BLAS thread for every test.

Float32 products are exact functions of their inputs only with one BLAS
thread: with several, OpenBLAS splits a batch differently from a single
sample, and "a batch equals its samples one by one" holds only to rounding.
The benchmarks measured one thread faster here anyway (docs/benchmarks.md).
"""

import json
import os

for _variable in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_variable, "1")

import pytest  # noqa: E402
from threadpoolctl import threadpool_limits  # noqa: E402

threadpool_limits(1)  # in case NumPy was loaded before this file (a plugin), and read the variables then


@pytest.fixture
def save_without_params(tmp_path):
    """``save(model, names) -> path``: the model saved as a file written before the parameters ``names`` existed."""
    import safetensors.numpy
    from safetensors import safe_open

    from cortexdev import io

    def save(model, names):
        io.save(model, tmp_path / "new.safetensors")
        with safe_open(tmp_path / "new.safetensors", "np") as f:
            metadata, tensors = f.metadata(), {name: f.get_tensor(name) for name in f.keys()}
        params = json.loads(metadata["params"])
        for name in names:
            del params[name]
        metadata["params"] = json.dumps(params)
        metadata["checksum"] = io._checksum(metadata, tensors)
        safetensors.numpy.save_file(tensors, tmp_path / "old.safetensors", metadata)
        return tmp_path / "old.safetensors"

    return save


# -- the teaching interface (cortexdev.teach): a live server and Debian's Chromium ---------------------------

CHROMIUM = "/usr/bin/chromium"
"""Debian's Chromium (``apt-get install -y chromium``; ``.ci/run`` installs it), driven by Playwright."""


@pytest.fixture(scope="session")
def chromium():
    """A headless Chromium (Playwright) for the whole session; skipped where Chromium or Playwright is missing."""
    sync_api = pytest.importorskip("playwright.sync_api")
    if not os.path.exists(CHROMIUM):
        pytest.skip(f"{CHROMIUM} is missing: apt-get install -y chromium")
    with sync_api.sync_playwright() as playwright:
        browser = playwright.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox"])
        yield browser
        browser.close()


@pytest.fixture
def live_server():
    """``live_server(app) -> base URL``: the ASGI app served by uvicorn in a thread on a free port, stopped after the test."""
    import socket
    import threading
    import time

    uvicorn = pytest.importorskip("uvicorn")
    servers = []

    def start(app) -> str:
        with socket.socket() as probe:
            probe.bind(("127.0.0.1", 0))
            port = probe.getsockname()[1]
        server = uvicorn.Server(uvicorn.Config(app, host="127.0.0.1", port=port, log_level="warning"))
        thread = threading.Thread(target=server.run, daemon=True)
        thread.start()
        deadline = time.time() + 20
        while not server.started:
            if time.time() > deadline or not thread.is_alive():
                raise RuntimeError("the test server did not start")
            time.sleep(0.02)
        servers.append((server, thread))
        return f"http://127.0.0.1:{port}"

    yield start
    for server, thread in servers:
        server.should_exit = True
        thread.join(timeout=10)


@pytest.fixture
def screenshots(request, tmp_path_factory):
    """``screenshots(page, name)``: keeps a screenshot under the run's ``--basetemp`` (``teach-screens/``) for inspection."""
    folder = tmp_path_factory.getbasetemp() / "teach-screens"
    folder.mkdir(exist_ok=True)

    def shoot(page, name: str):
        path = folder / f"{request.node.name}-{name}.png"
        page.screenshot(path=str(path), full_page=True)
        return path

    return shoot
