"""Navigation workspace (Fig. 2.12): a CarRacing track frame by frame, rewards for the covert level, headings, drives.

The teacher of Fig. 2.12 sees the six boundary points of the covert
behaviour on the road image and tags the desired path for the overt one.
Here, on :class:`~cortexdev.navigation.env.RoadEnv`:

- *frames*: the track is stepped by the teacher driver
  (:class:`~cortexdev.navigation.collect.TeacherDriver`, with its exploration
  noise). On each new frame the agent's covert level runs steps 1-3
  (:meth:`~cortexdev.navigation.agent.NavigationAgent.covert_act`): per
  window, the state it matched, its Q-values there and the boundary type it
  chose to attend to;
- *reward / punish*: +1 or -1 on the type a window chose
  (:meth:`~cortexdev.navigation.agent.NavigationAgent.covert_reward`),
  applied at once to every state of the window's queue with no next state,
  so the Q-values shown change with the verdict;
- *heading*: a click on the view is the desired path's direction, learned by
  the overt level (``learn_overt`` on the frame's ``locate``). The mapping
  (:func:`click_heading`): CarRacing draws the car at a fixed point of its
  1000×800 surface, (W/2, 3H/4) after its vertical flip, facing up, with the
  world scaled equally along both axes; resized to the 160×128 frame that is
  column 80, row 96 (:data:`CAR_PIXEL`), the bottom edge of the view
  (frame rows 16-95). A view point (x, y) is frame point (x, y + 16), and its
  heading is ``atan2(80 - x, 96 - (y + 16))``: radians, counter-clockwise
  positive, 0 straight ahead, as ``info["truth"]["heading"]`` is;
- *drive*: the closed loop of :func:`cortexdev.experiments.navigation.closed_loop`
  as a job, from the current frame: the agent's heading once its overt level
  has learned a heading (else the teacher's, and the page says which), the
  teacher's steering gain and speed control; every frame is drawn with the
  agent's attended locations and the heading and streamed as MJPEG
  (``multipart/x-mixed-replace``). With ``learn`` the agent also learns each
  frame from the ground truth as it goes (the script's teacher of §2.7);
- *state*: the agent (``agent.safetensors``, :func:`cortexdev.io.save`) and the
  teacher's record (``teach.json``: track seed, the verdicts and headings
  given) are saved atomically and reloaded on the next start; the track
  itself restarts at its first frame. Each change asks a thread of the
  workspace's to save, which does so holding the workspace's lock (a
  consistent agent and record); changes made during a save are saved
  together by the next one, and a request that changed the state is answered
  once its change is on disk (:meth:`NavigationWorkspace.flush`), so a killed
  server loses at most the step in flight. A drive is saved when it ends:
  a server killed during a drive loses what the drive learned.
"""

from __future__ import annotations

import math
import threading
import time
from typing import Literal

import numpy as np
from pydantic import BaseModel, Field, StrictInt

from cortexdev.teach.workspace import Job, NotFound, Workspace, encode_png

__all__ = ["CAR_PIXEL", "NavigationWorkspace", "click_heading", "heading_point", "MAX_DRIVE_STEPS", "STREAM_BOUNDARY"]

CAR_PIXEL = (80.0, 96.0)
"""(column, row) of the car in frame coordinates: CarRacing's (W/2, 3H/4) of the 1000×800 surface, × 0.16."""
MAX_DRIVE_STEPS = 5000
"""Longest drive, frames."""
MAX_STEP_FRAMES = 200
"""Most frames one step request advances."""
MAX_RECORD = 2000
"""Verdicts and headings kept in the teacher's record (the latest; the totals count all)."""
EPISODE_STEPS = 3000
"""Frames after which a track is over and restarts (a lap at the teacher's speed takes about 1000)."""
STREAM_BOUNDARY = "frame"
"""The MJPEG stream's multipart boundary."""
SCALE = 4
"""Pixels per view pixel in the streamed frames."""
_WINDOW_COLOURS = ((3, 169, 244), (255, 152, 0))  # left-edge windows, right-edge windows
_HEADING_COLOURS = {"agent": (76, 175, 80), "teacher": (255, 255, 255), "clicked": (233, 30, 99)}  # as the page draws them


def click_heading(x: float, y: float) -> float:
    """Heading (rad, counter-clockwise +, 0 ahead) toward view point (x, y): 0 <= x < 160, 0 <= y < 80.

    Continuous view coordinates: pixel (i, j) covers [i, i + 1) × [j, j + 1).
    ValueError for a point off the view.
    """
    from cortexdev.navigation.road import FRAME_SHAPE, VIEW_ROWS

    values = []
    for name, value, size in (("x", x, FRAME_SHAPE[1]), ("y", y, VIEW_ROWS[1] - VIEW_ROWS[0])):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise ValueError(f"{name} must be a finite number, got {value!r}")
        if not 0 <= value < size:
            raise ValueError(f"the click ({x!r}, {y!r}) is off the view: x must be in [0, {FRAME_SHAPE[1]}) and "
                             f"y in [0, {VIEW_ROWS[1] - VIEW_ROWS[0]}) view pixels")
        values.append(float(value))
    column, row = values[0], values[1] + VIEW_ROWS[0]
    return math.atan2(CAR_PIXEL[0] - column, CAR_PIXEL[1] - row)


def heading_point(heading: float, length: float = 40.0) -> tuple[float, float]:
    """The view point ``length`` pixels from the car toward ``heading`` (the inverse of :func:`click_heading`)."""
    from cortexdev.navigation.road import VIEW_ROWS

    return (CAR_PIXEL[0] - length * math.sin(heading), CAR_PIXEL[1] - VIEW_ROWS[0] - length * math.cos(heading))


class Track(BaseModel):
    seed: int = Field(ge=0, lt=2**31)


class Step(BaseModel):
    frames: int = Field(1, ge=1, le=MAX_STEP_FRAMES)


class Verdict(BaseModel):
    """The teacher's reward (+1) or punishment (-1) of window ``window``'s type on frame ``t`` (the current one if None)."""

    window: StrictInt
    reward: StrictInt
    t: StrictInt | None = None


class Click(BaseModel):
    """The desired path's direction: a view point (x, y), view pixels, on frame ``t`` (the current one if None)."""

    x: float
    y: float
    t: int | None = None


class Drive(BaseModel):
    steps: int = Field(300, ge=1, le=MAX_DRIVE_STEPS)
    driver: Literal["auto", "agent", "teacher"] = "auto"
    learn: bool = False


class NavigationWorkspace(Workspace):
    name = "navigation"

    def __init__(self, state_dir, track_seed: int = 0, n_types: int = 5, noise_std: float = 0.3, random_state: int = 0):
        from cortexdev.navigation.agent import NavigationAgent

        super().__init__(state_dir)
        saved = self.load_json("teach", {})
        self.track_seed = int(saved.get("track_seed", track_seed))
        self.record = {key: list(saved.get(key, [])) for key in ("verdicts", "headings")}
        self.totals = {"rewards": 0, "punishments": 0, "headings": 0} | dict(saved.get("totals", {}))
        self.noise_std = noise_std
        self.agent = self.load_model("agent")
        if self.agent is None:
            self.agent = NavigationAgent(n_types=n_types, random_state=random_state)
        self.env = None
        self.t = 0
        self.over = False
        self.actions: np.ndarray | None = None
        self.verdicts: dict[int, list[int]] = {}
        self.clicked: float | None = None
        self._stream = threading.Condition()
        self._frame_jpeg: bytes | None = None
        self._frame_number = 0
        self._driving = False
        self._saver = _WriteBehind(self._save)

    # -- the track ----------------------------------------------------------------------------------------

    def _ensure_track(self) -> None:
        if self.env is None:
            self.new_track(self.track_seed)

    def new_track(self, seed: int) -> dict:
        """Start track ``seed`` at its first frame (after the zoom animation), the agent attending to it."""
        from cortexdev.navigation.collect import TeacherDriver
        from cortexdev.navigation.env import RoadEnv

        if self.env is None:
            self.env = RoadEnv(max_episode_steps=EPISODE_STEPS)
        self.observation, self.info = self.env.reset(seed=int(seed))
        self.teacher = TeacherDriver(noise_std=self.noise_std, random_state=int(seed))
        self.track_seed, self.t, self.over = int(seed), 0, False
        self._attend()
        self._changed()
        return self.describe()

    def step(self, frames: int = 1) -> dict:
        """Advance ``frames`` frames with the teacher driver; the agent attends to the last one."""
        self._ensure_track()
        if self.over:
            return self.new_track(self.track_seed)
        for _ in range(frames):
            action, _ = self.teacher.act(self.info["truth"])
            if self._advance(action):
                break
        self._attend()
        self._changed()
        return self.describe()

    def _advance(self, action) -> bool:
        """One environment step; True when the track is over."""
        self.observation, _, terminated, truncated, self.info = self.env.step(action)
        self.t += 1
        self.over = bool(terminated or truncated)
        return self.over

    def _attend(self) -> None:
        """Steps 1-3 of the covert level on the current frame (the proposals the teacher judges)."""
        self.actions = self.agent.covert_act(self.observation["view"])
        self.verdicts, self.clicked = {}, None

    def _check_current(self, t) -> None:
        if t is not None and t != self.t:
            raise ValueError(f"the page shows frame {t}, but the track is at frame {self.t}: reload the frame")

    # -- teaching -----------------------------------------------------------------------------------------

    def reward(self, window: int, reward: int, t: int | None = None) -> dict:
        """The teacher's verdict (+1 / -1) on the type window ``window`` attends to; the Q-values before and after."""
        self._ensure_track()
        self._check_current(t)
        if not isinstance(window, int) or not 0 <= window < len(self.actions):
            raise NotFound(f"no window {window!r}: windows are 0..{len(self.actions) - 1}")
        if isinstance(reward, bool) or reward not in (-1, 1):
            raise ValueError(f"a verdict is +1 (reward) or -1 (punish), got {reward!r}")
        motivation = self.agent.motivation_[window]
        state = int(motivation.queue_[0])
        before = motivation.q_values_[state].tolist()
        action = int(self.actions[window])
        self.agent.covert_reward(window, float(reward), action, end_episode=True)
        self.verdicts.setdefault(window, []).append(int(reward))
        self.totals["rewards" if reward > 0 else "punishments"] += 1
        self._log("verdicts", {"track_seed": self.track_seed, "t": self.t, "window": window, "action": action,
                               "state": state, "reward": int(reward)})
        self._changed()
        return {"window": window, "action": action, "state": state, "reward": int(reward), "before": before,
                "after": motivation.q_values_[state].tolist(), "frame": self.describe()}

    def set_heading(self, x: float, y: float, t: int | None = None) -> dict:
        """The teacher's heading, from a click at view point (x, y), learned by the overt level (steps 7-10)."""
        heading = click_heading(x, y)
        self._ensure_track()
        self._check_current(t)
        view, path = self.observation["view"][None], self.observation["path"][None]
        self.agent.learn_overt(self.agent.locate(view), path, np.array([heading]))
        self.clicked = heading
        self.totals["headings"] += 1
        self._log("headings", {"track_seed": self.track_seed, "t": self.t, "x": float(x), "y": float(y),
                               "heading": heading})
        self._changed()
        return {"heading": heading, "heading_deg": math.degrees(heading), "frame": self.describe()}

    def _log(self, kind: str, entry: dict) -> None:
        self.record[kind] = (self.record[kind] + [entry])[-MAX_RECORD:]

    def reset(self) -> dict:
        """Forget the agent and the teacher's record; the track restarts."""
        from cortexdev.navigation.agent import NavigationAgent

        self.agent = NavigationAgent(**self.agent.get_params())
        self.record = {"verdicts": [], "headings": []}
        self.totals = {"rewards": 0, "punishments": 0, "headings": 0}
        return self.new_track(self.track_seed)

    # -- what the page shows ------------------------------------------------------------------------------

    def trained(self) -> bool:
        """True once the overt level has learned a heading: the agent can drive."""
        return hasattr(self.agent, "heading_") and hasattr(self.agent.heading_, "tree_")

    def describe(self) -> dict:
        """The current frame: per window its box, the type the agent attends to and the matched state's Q-values."""
        from cortexdev.navigation.agent import attended_locations
        from cortexdev.navigation.road import VIEW_ROWS, WINDOW_ORIGINS, WINDOW_SHAPE, WINDOW_SIDES, boundary_types

        self._ensure_track()
        agent, truth = self.agent, self.info["truth"]
        n_types = agent.n_types
        types = boundary_types(truth["edge_x"], n_types)
        attended = attended_locations(self.actions, n_types)
        windows = []
        for i, ((x0, y0), side) in enumerate(zip(WINDOW_ORIGINS, WINDOW_SIDES)):
            motivation = agent.motivation_[i]
            state = int(motivation.queue_[0])
            windows.append({
                "window": i, "side": side, "box": [x0, y0 - VIEW_ROWS[0], WINDOW_SHAPE[1], WINDOW_SHAPE[0]],
                "action": int(self.actions[i]), "attended_x": float(attended[i]), "state": state,
                "q_values": motivation.q_values_[state].tolist(), "state_age": int(motivation.ages_[state]),
                "states": int(agent.windows_[i].n_prototypes_), "truth": int(types[i]),
                "verdicts": self.verdicts.get(i, []),
            })
        predicted = None
        if self.trained():
            predicted = float(agent.predict(self.observation["view"][None], self.observation["path"][None])[0])
        return {
            "track_seed": self.track_seed, "t": self.t, "over": self.over, "n_types": n_types,
            "range_width": WINDOW_SHAPE[1] / n_types, "car": [CAR_PIXEL[0], CAR_PIXEL[1] - VIEW_ROWS[0]],
            "view": {"width": int(self.observation["view"].shape[1]), "height": int(self.observation["view"].shape[0])},
            "windows": windows,
            "heading": {"teacher": float(truth["heading"]), "clicked": self.clicked, "agent": predicted},
            "speed": float(truth["speed"]), "driver": "agent" if self.trained() else "teacher",
            "agent": self.agent_summary(),
        }

    def agent_summary(self) -> dict:
        agent = self.agent
        covert = hasattr(agent, "windows_")
        return {
            "frames_seen": int(agent.n_frames_seen_) if covert else 0,
            "states": [int(tree.n_prototypes_) if hasattr(tree, "tree_") else 0 for tree in agent.windows_] if covert else [],
            "rewards": int(agent.covert_rewards_[0]) if covert else 0,
            "punishments": int(agent.covert_rewards_[1]) if covert else 0,
            "heading_prototypes": int(agent.heading_.n_prototypes_) if self.trained() else 0,
            "imposed": int(getattr(agent, "imposed_", 0)),
            "trained": self.trained(),
        }

    def view_png(self) -> bytes:
        self._ensure_track()
        return encode_png(self.observation["view"])

    def state(self) -> dict:
        return super().state() | {"track_seed": self.track_seed, "t": self.t, "agent": self.agent_summary(),
                                  "totals": dict(self.totals), "driver": "agent" if self.trained() else "teacher"}

    # -- drive --------------------------------------------------------------------------------------------

    def drive(self, job: Job, steps: int, driver: str, learn: bool) -> dict:
        """The closed loop from the current frame, every frame drawn and published to the stream (run as a job).

        ``driver`` "agent" steers by the agent's heading, "teacher" by the
        ground truth's, "auto" by the agent's once it has learned a heading.
        The teacher's steering gain and speed control drive either way.
        """
        from cortexdev.navigation.collect import TeacherDriver
        from cortexdev.navigation.road import boundary_types

        steering = TeacherDriver()  # the closed loop's: no noise
        started, frames, total_reward = time.perf_counter(), 0, 0.0
        result = {"driver": None, "frames": 0}
        try:
            for _ in range(steps):
                with self.access(write=False):
                    if self.over:
                        break
                    agent_drives = driver == "agent" or (driver == "auto" and self.trained())
                    result["driver"] = "agent" if agent_drives else "teacher"
                    view, path = self.observation["view"][None], self.observation["path"][None]
                    truth = dict(self.info["truth"])
                    if learn:
                        self.agent.learn_covert(view, boundary_types(truth["edge_x"], self.agent.n_types)[None])
                    located = self.agent.locate(view)
                    if learn:
                        self.agent.learn_overt(located, path, np.array([truth["heading"]]))
                    located = located[0]
                    if agent_drives:
                        truth["heading"] = self._heading(located, path)
                    self._publish(self._render(located, float(truth["heading"]), f"{result['driver']} drives", result["driver"]))
                    action, _ = steering.act(truth)
                    self.observation, reward, terminated, truncated, self.info = self.env.step(action)
                    self.t += 1
                    self.over = bool(terminated or truncated)
                    frames, total_reward = frames + 1, total_reward + reward
                job.step()
        finally:
            seconds = time.perf_counter() - started
            result |= {"frames": frames, "seconds": seconds, "frames_per_second": frames / seconds if seconds else 0.0,
                       "reward": total_reward, "t": self.t, "over": self.over,
                       "tiles_fraction": float(self.info["truth"]["tiles_visited"]) / len(self.env.car_racing.track)}
            with self.access(write=False):
                self._attend()
                self._changed()
            job.result = result
            with self._stream:
                self._driving = False
                self._stream.notify_all()
        return result

    def _heading(self, located, path) -> float:
        from cortexdev.navigation.agent import road_vector

        return float(self.agent.heading_.predict(road_vector(located[None], path, self.agent.n_types))[0])

    def _render(self, located, heading: float, caption: str, whose: str) -> bytes:
        """The view ×SCALE as JPEG, with the windows, the attended locations and the heading drawn."""
        import io

        from PIL import Image, ImageDraw

        from cortexdev.navigation.agent import attended_locations
        from cortexdev.navigation.road import VIEW_ROWS, WINDOW_ORIGINS, WINDOW_SHAPE

        view = self.observation["view"]
        image = Image.fromarray(view).resize((view.shape[1] * SCALE, view.shape[0] * SCALE), Image.NEAREST)
        draw = ImageDraw.Draw(image)
        attended = None if located is None else attended_locations(located, self.agent.n_types)
        for i, (x0, y0) in enumerate(WINDOW_ORIGINS):
            colour = _WINDOW_COLOURS[i // 3]
            top = (y0 - VIEW_ROWS[0]) * SCALE
            draw.rectangle([x0 * SCALE, top, (x0 + WINDOW_SHAPE[1]) * SCALE - 1, top + WINDOW_SHAPE[0] * SCALE - 1],
                           outline=colour)
            if attended is not None:
                x = attended[i] * SCALE
                draw.line([x, top + 4, x, top + WINDOW_SHAPE[0] * SCALE - 4], fill=colour, width=5)
        car = (CAR_PIXEL[0] * SCALE, (CAR_PIXEL[1] - VIEW_ROWS[0]) * SCALE)
        tip = tuple(v * SCALE for v in heading_point(heading))
        draw.line([car, tip], fill=_HEADING_COLOURS[whose], width=4)
        draw.text((6, 4), f"{caption}  frame {self.t}  heading {math.degrees(heading):+.1f} deg", fill=(255, 255, 255))
        buffer = io.BytesIO()
        image.save(buffer, format="JPEG", quality=80)
        return buffer.getvalue()

    def _publish(self, jpeg: bytes) -> None:
        with self._stream:
            self._frame_jpeg = jpeg
            self._frame_number += 1
            self._stream.notify_all()

    def latest_jpeg(self) -> bytes:
        """The last frame a drive drew, or the current frame drawn now."""
        if self._frame_jpeg is not None and self._driving:
            return self._frame_jpeg
        self._ensure_track()
        located = self.agent.locate(self.observation["view"][None])[0]
        if self.clicked is not None:
            return self._render(located, self.clicked, "your heading", "clicked")
        return self._render(located, float(self.info["truth"]["heading"]), "the teacher's heading", "teacher")

    def stream(self, wait: float = 10.0):
        """MJPEG parts: the latest frame, then each new one while a drive runs; ends with the drive."""
        with self.access(write=False):
            jpeg, seen = self.latest_jpeg(), self._frame_number
        yield _part(jpeg)
        while True:
            with self._stream:
                self._stream.wait_for(lambda: self._frame_number != seen or not self._driving, timeout=wait)
                if self._frame_number == seen:
                    return
                jpeg, seen = self._frame_jpeg, self._frame_number
            yield _part(jpeg)

    # -- state --------------------------------------------------------------------------------------------

    def _changed(self) -> None:
        self._saver.request()

    def flush(self, timeout: float = 60.0) -> bool:
        """Wait until the latest change is on disk; False if that took longer than ``timeout`` seconds."""
        return self._saver.flush(timeout)

    def close(self) -> None:
        """Stop a drive and wait for the latest change to reach the disk (the server calls it when it stops)."""
        super().close()
        if self.job is not None and self.job.thread is not None:
            self.job.thread.join(timeout=10)
        self.flush()

    def _save(self) -> None:
        with self._lock:
            self.save_model("agent", self.agent)
            self.save_json("teach", {"track_seed": self.track_seed, "totals": self.totals, **self.record})

    def router(self):
        from fastapi import APIRouter
        from fastapi.responses import Response, StreamingResponse

        router = APIRouter()

        def written(change):
            """``change()`` under the lock, answered once it is on disk: a kill loses at most the step in flight."""
            with self.access():
                answer = change()
            self.flush()
            return answer

        @router.get("/frame")
        def frame():
            with self.access(write=False):
                return self.describe()

        @router.get("/frame.png")
        def frame_image():
            with self.access(write=False):
                return Response(self.view_png(), media_type="image/png", headers={"Cache-Control": "no-store"})

        @router.post("/track")
        def track(body: Track):
            return written(lambda: self.new_track(body.seed))

        @router.post("/step")
        def step(body: Step):
            return written(lambda: self.step(body.frames))

        @router.post("/reward")
        def reward(body: Verdict):
            return written(lambda: self.reward(body.window, body.reward, body.t))

        @router.post("/heading")
        def heading(body: Click):
            return written(lambda: self.set_heading(body.x, body.y, body.t))

        @router.post("/reset")
        def reset():
            return written(lambda: self.reset())

        @router.post("/drive")
        def drive(body: Drive):
            with self.access():
                self._ensure_track()
                if body.driver == "agent" and not self.trained() and not body.learn:
                    raise ValueError("the agent has learned no heading yet: click a heading first, or drive as the teacher")
                if self.over:
                    self.new_track(self.track_seed)
                self._driving = True
                return self.start_job("drive", body.steps,
                                      lambda job: self.drive(job, body.steps, body.driver, body.learn)).as_dict()

        @router.get("/drive/stream")
        def stream():
            return StreamingResponse(self.stream(), media_type=f"multipart/x-mixed-replace; boundary={STREAM_BOUNDARY}",
                                     headers={"Cache-Control": "no-store"})

        @router.get("/drive/latest.jpg")
        def latest():
            with self.access(write=False):
                return Response(self.latest_jpeg(), media_type="image/jpeg", headers={"Cache-Control": "no-store"})

        return router


class _WriteBehind:
    """Calls ``save()`` in a thread of its own after each :meth:`request`; requests made during a save share the next.

    The thread is not a daemon, so a server that stops finishes the save it
    owes; it ends after ``idle`` seconds without a request (and starts again
    with the next).
    """

    def __init__(self, save, idle: float = 1.0):
        self._save = save
        self._idle = idle
        self._wanted = self._done = 0
        self._changes = threading.Condition()
        self._thread: threading.Thread | None = None

    def request(self) -> None:
        with self._changes:
            self._wanted += 1
            if self._thread is None:
                self._thread = threading.Thread(target=self._run, name="teach-navigation-save")
                self._thread.start()
            self._changes.notify_all()

    def flush(self, timeout: float = 60.0) -> bool:
        with self._changes:
            return self._changes.wait_for(lambda: self._done >= self._wanted, timeout)

    def _run(self) -> None:
        while True:
            with self._changes:
                if not self._changes.wait_for(lambda: self._wanted > self._done, self._idle):
                    self._thread = None
                    return
                wanted = self._wanted
            try:
                self._save()
            except Exception as error:  # noqa: BLE001 - a failed save is reported; the next change tries again
                print(f"teach: the navigation state could not be saved ({type(error).__name__}: {error})")
            with self._changes:
                self._done = wanted
                self._changes.notify_all()


def _part(jpeg: bytes) -> bytes:
    return (f"--{STREAM_BOUNDARY}\r\nContent-Type: image/jpeg\r\nContent-Length: {len(jpeg)}\r\n\r\n").encode() + jpeg + b"\r\n"
