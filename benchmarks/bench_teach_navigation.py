"""The teaching interface's navigation workspace: server time of one reward step, and frames/s of the drive stream.

Against a live server (uvicorn in a thread, as ``cortexdev teach`` runs it):

- *reward step*: ``POST /api/navigation/reward`` one window at a time, the
  server's share (``NavigationWorkspace.reward`` inside the workspace lock)
  and the whole request seen by an HTTP client, at two agent sizes (the
  agent grown by a learning drive in between); the agent's save, written
  behind the response, timed beside it;
- *drive stream*: a drive of ``--frames`` frames, once by the teacher and
  once by the agent; the MJPEG parts a client reads from
  ``/api/navigation/drive/stream`` per second, and the job's own rate.

Run from the repository root::

    OPENBLAS_NUM_THREADS=1 SDL_VIDEODRIVER=dummy PYTHONPATH=src python benchmarks/bench_teach_navigation.py [--quick] [--json PATH]
"""

import os

for _variable in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_variable, "1")
os.environ.setdefault("SDL_VIDEODRIVER", "dummy")

import argparse  # noqa: E402
import json  # noqa: E402
import socket  # noqa: E402
import statistics  # noqa: E402
import tempfile  # noqa: E402
import threading  # noqa: E402
import time  # noqa: E402

import httpx  # noqa: E402
import uvicorn  # noqa: E402
from _harness import machine  # noqa: E402

from cortexdev.teach.server import create_app  # noqa: E402


def _serve(app) -> tuple[str, uvicorn.Server]:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    server = uvicorn.Server(uvicorn.Config(app, host="127.0.0.1", port=port, log_level="warning"))
    threading.Thread(target=server.run, daemon=True).start()
    while not server.started:
        time.sleep(0.02)
    return f"http://127.0.0.1:{port}/api/navigation", server


def _rewards(client, api, workspace, n: int) -> dict:
    server, request = [], []
    for i in range(n):
        start = time.perf_counter()
        with workspace.access():
            workspace.reward(i % 6, 1 if i % 2 else -1)
        server.append(time.perf_counter() - start)
        workspace.flush()
        start = time.perf_counter()
        client.post(f"{api}/reward", json={"window": i % 6, "reward": 1}).raise_for_status()
        request.append(time.perf_counter() - start)
        workspace.flush()
    start = time.perf_counter()
    workspace._save()
    save = time.perf_counter() - start
    return {"states_per_window": workspace.agent_summary()["states"][0], "server_ms": 1e3 * statistics.median(server),
            "request_ms": 1e3 * statistics.median(request), "save_ms": 1e3 * save}


def _drive(client, api, frames: int, driver: str) -> dict:
    client.post(f"{api}/drive", json={"steps": frames, "driver": driver}).raise_for_status()
    stamps = []
    with client.stream("GET", f"{api}/drive/stream", timeout=120) as stream:
        for chunk in stream.iter_bytes():
            stamps.extend([time.perf_counter()] * chunk.count(b"Content-Type: image/jpeg"))
    while (job := client.get(f"{api}/job").json())["state"] == "running":
        time.sleep(0.05)
    received = (len(stamps) - 1) / (stamps[-1] - stamps[0]) if len(stamps) > 1 else 0.0
    return {"driver": job["result"]["driver"], "frames": job["result"]["frames"], "parts_received": len(stamps),
            "stream_frames_per_second": received, "job_frames_per_second": job["result"]["frames_per_second"]}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer rewards and a shorter drive (about 30 s)")
    parser.add_argument("--frames", type=int, default=None, help="frames per drive (default 300, quick 100)")
    parser.add_argument("--json", metavar="PATH", help="also write the numbers to this JSON file")
    args = parser.parse_args()
    frames = args.frames or (100 if args.quick else 300)
    n_rewards = 20 if args.quick else 60
    with tempfile.TemporaryDirectory() as folder:
        app = create_app(folder, workspaces=("navigation",))
        workspace = app.state.workspaces["navigation"]
        api, server = _serve(app)
        try:
            with httpx.Client() as client:
                client.get(f"{api}/frame").raise_for_status()
                rewards = [_rewards(client, api, workspace, n_rewards)]
                client.post(f"{api}/drive", json={"steps": frames, "learn": True}).raise_for_status()
                while client.get(f"{api}/job").json()["state"] == "running":
                    time.sleep(0.1)
                rewards.append(_rewards(client, api, workspace, n_rewards))
                drives = [_drive(client, api, frames, "teacher"), _drive(client, api, frames, "agent")]
        finally:
            workspace.flush()
            server.should_exit = True
    print(json.dumps(machine()))
    print(f"{'states/window':>13}  {'reward, server ms':>17}  {'reward, request ms':>18}  {'save (behind) ms':>16}")
    for row in rewards:
        print(f"{row['states_per_window']:>13}  {row['server_ms']:>17.2f}  {row['request_ms']:>18.2f}  {row['save_ms']:>16.1f}")
    print(f"\n{'driver':>8}  {'frames':>6}  {'stream frames/s':>15}  {'job frames/s':>12}")
    for row in drives:
        print(f"{row['driver']:>8}  {row['frames']:>6}  {row['stream_frames_per_second']:>15.1f}  {row['job_frames_per_second']:>12.1f}")
    if args.json:
        with open(args.json, "w") as out:
            json.dump({"machine": machine(), "frames": frames, "rewards": rewards, "drives": drives}, out, indent=1)


if __name__ == "__main__":
    main()
