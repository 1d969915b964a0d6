"""Where-What workspace (§5.8): the network's three attention modes on a stimulus or the teacher's own image.

The network is a :class:`~cortexdev.wwn.network.WhereWhatNetwork` trained in
the workspace on the paper task (:mod:`cortexdev.experiments.wwn`: the five
objects of :func:`~cortexdev.data.photos.paper_objects`, each at every
position, pasted on the training photographs). "Train" is a job: ``epochs``
more epochs (or from scratch), cancellable between chunks of
:data:`CHUNK` stimuli; the epochs completed before a cancel are kept. After
training the network is tested, learning frozen, on every (object,
position) pair pasted on the held-out test photographs, in the three modes.

A query takes a test stimulus (by index) or the teacher's upload (cropped to
its central square and resized to the network's input with scikit-image)
and one mode: free viewing, position given (the teacher clicks the image;
the click goes to the position whose window centre is nearest, and PM is
imposed there) or type given (TM imposed). The answer is the network's
(:meth:`~cortexdev.wwn.network.WhereWhatNetwork.respond`): the attended
location (PM's answer: the top-left corner of the object window), the type
(TM's), the winning V2 neuron and its bottom-up weights, and the V2, PP, IT,
PM and TM pre-responses as maps.

State under ``--state DIR/wwn/``: ``network.safetensors``, ``upload.png``
(the upload as the network sees it, 8 bits) and ``teach.json`` (the scores
of the saved network), each written atomically.
"""

from __future__ import annotations

import copy
import functools
import time
from typing import Literal

import numpy as np
from fastapi import HTTPException, Request, Response
from pydantic import BaseModel, Field

from cortexdev.teach.workspace import Cancelled, Job, NotFound, Workspace, decode_image, encode_png

__all__ = ["WhereWhatWorkspace", "DEFAULT_EPOCHS", "MAX_EPOCHS", "CHUNK"]

DEFAULT_EPOCHS = 5
"""Epochs a "train" request runs unless it says otherwise."""
MAX_EPOCHS = 30
"""Most epochs one request may ask for (the dissertation's whole run)."""
CHUNK = 200
"""Stimuli learned between two progress steps (a cancel takes effect after the chunk in flight)."""
TEST_SEED = 99
"""Seeds the test stimuli (the held-out photographs' crops)."""
INPUT_SIZE, OBJECT_SIZE = 40, 21
"""The paper task's image and object sides (pixels)."""
N_POSITIONS = INPUT_SIZE - OBJECT_SIZE + 1
UPLOAD_TYPES = ("image/", "application/octet-stream")
"""Content types an upload may declare (or none)."""


class Train(BaseModel):
    """Train ``epochs`` more epochs on the paper task; ``fresh`` starts from a new network."""

    epochs: int = Field(DEFAULT_EPOCHS, ge=1, le=MAX_EPOCHS)
    fresh: bool = False


class Attend(BaseModel):
    """A query: the image (a test stimulus by index, or the upload) and the attention mode.

    ``click`` (x, y) in image pixels, for position given; ``type`` (index), for type given.
    """

    image: Literal["stimulus", "upload"] = "stimulus"
    stimulus: int = 0
    mode: Literal["free", "position", "type"] = "free"
    click: list[float] | None = Field(None, min_length=2, max_length=2)
    type: int | None = None


class WhereWhatWorkspace(Workspace):
    name = "wwn"

    def __init__(self, state_dir, *, seed: int = 0, network: dict | None = None):
        super().__init__(state_dir)
        self.seed = int(seed)
        self.network_params = dict(network or {})
        self.net = self._usable(self.load_model("network"))
        saved = self.load_json("teach", {})
        seen = getattr(self.net, "n_samples_seen_", None)
        self.scores = saved.get("scores") if seen is not None and saved.get("scored_samples") == seen else None
        self.uploaded = self._load_upload()

    # -- the paper task -------------------------------------------------------------------------------

    def task(self) -> dict:
        """Objects, names, training photographs and the test stimuli (:func:`paper_task`)."""
        return paper_task()

    def _new_network(self):
        from cortexdev.wwn.network import WhereWhatNetwork

        return WhereWhatNetwork(n_types=len(self.task()["names"]), input_size=INPUT_SIZE, object_size=OBJECT_SIZE,
                                random_state=self.seed, **self.network_params)

    def per_epoch(self) -> int:
        """Stimuli in one epoch: every (object, position) pair once."""
        return len(self.task()["names"]) * N_POSITIONS**2

    def _usable(self, net):
        """A loaded network if it fits the paper task (5 types, 40×40 images, 21×21 objects), else None."""
        from cortexdev.wwn.network import WhereWhatNetwork

        if net is None:
            return None
        if not isinstance(net, WhereWhatNetwork) or (net.n_types, net.input_size, net.object_size) != (
                5, INPUT_SIZE, OBJECT_SIZE) or not hasattr(net, "v2_"):
            print(f"teach: {self.dir / 'network.safetensors'} is not a trained Where-What Network of the paper task; "
                  "starting without one")
            return None
        return net

    def epochs_trained(self) -> float:
        return 0.0 if self.net is None else self.net.n_samples_seen_ / self.per_epoch()

    def train(self, job: Job, epochs: int, fresh: bool) -> dict:
        """``epochs`` more epochs of the paper task (run as a job) on a copy, then tested and swapped in."""
        from cortexdev.data import where_what_stimuli

        task = self.task()
        with self.access(write=False):
            net = self._new_network() if fresh or self.net is None else copy.deepcopy(self.net)
        first = getattr(net, "n_samples_seen_", 0) // self.per_epoch()
        kept, completed = None, 0
        try:
            for k in range(epochs):
                # Epoch e of a network's life always sees the same stimuli: seeded by (seed, e).
                X, P, T = where_what_stimuli(task["objects"], task["train"], input_size=INPUT_SIZE,
                                             rng=np.random.default_rng([self.seed, first + k]))
                for start in range(0, len(X), CHUNK):
                    part = slice(start, start + CHUNK)
                    net.partial_fit(X[part], P[part], T[part])
                    job.step(len(X[part]))
                completed += 1
                kept = net if completed == epochs else copy.deepcopy(net)
        except Cancelled:
            pass
        if kept is None:
            return {"epochs": 0, "epochs_trained": self.epochs_trained(), "scores": self.scores}
        scores = kept.evaluate(*task["test"])
        with self.access(write=False):
            self.net, self.scores = kept, scores
            self.save_model("network", kept)
            self._save()
        return {"epochs": completed, "epochs_trained": self.epochs_trained(), "scores": scores}

    # -- images ---------------------------------------------------------------------------------------

    def stimulus(self, index: int) -> tuple[np.ndarray, dict]:
        """Test stimulus ``index``: the image and its truth (the object's position and type)."""
        X, P, T = self.task()["test"]
        if not isinstance(index, int) or not 0 <= index < len(X):
            raise NotFound(f"no stimulus {index!r}: the test stimuli are 0..{len(X) - 1}")
        t = int(T[index])
        return X[index], {"position": [int(v) for v in P[index]], "type": t, "type_name": self.task()["names"][t]}

    def image(self, kind: str, index: int = 0) -> tuple[np.ndarray, dict | None]:
        if kind == "upload":
            if self.uploaded is None:
                raise NotFound("no image uploaded yet")
            return self.uploaded, None
        if kind != "stimulus":
            raise ValueError(f"image must be 'stimulus' or 'upload', got {kind!r}")
        return self.stimulus(index)

    def describe(self, index: int) -> dict:
        _, truth = self.stimulus(index)
        return {"index": index, "n_stimuli": len(self.task()["test"][0]), "truth": truth}

    def upload(self, data: bytes) -> dict:
        """The teacher's image: its central square, resized to 40×40 (scikit-image), kept at 8 bits."""
        from skimage.transform import resize

        from cortexdev._files import write_atomic

        image = decode_image(data)
        height, width = image.shape
        side = min(height, width)
        top, left = (height - side) // 2, (width - side) // 2
        size = INPUT_SIZE
        small = resize(image[top : top + side, left : left + side], (size, size), anti_aliasing=True)
        pixels = np.clip(np.round(small * 255.0), 0, 255).astype(np.uint8)
        write_atomic(str(self.dir / "upload.png"), encode_png(pixels))
        self.uploaded = pixels / 255.0
        return {"width": width, "height": height, "cropped": side, "size": size}

    def _load_upload(self) -> np.ndarray | None:
        path = self.dir / "upload.png"
        if not path.exists():
            return None
        try:
            image = decode_image(path.read_bytes())
        except ValueError as error:
            print(f"teach: {path} could not be read ({error}); ignored")
            return None
        size = INPUT_SIZE
        return image if image.shape == (size, size) else None

    # -- attention ------------------------------------------------------------------------------------

    def nearest_position(self, click) -> list[int]:
        """The position (row, col) whose object window has its centre nearest to ``click`` (x, y) in image pixels."""
        net = self._trained()
        x, y = (float(v) for v in click)
        size = net.input_size
        if not (np.isfinite(x) and np.isfinite(y) and 0 <= x <= size and 0 <= y <= size):
            raise ValueError(f"a click is (x, y) inside the {size}×{size} image, got {list(click)!r:.60}")
        half = net.object_size / 2  # window (r, c) spans rows r .. r + object_size: its centre is r + half
        return [int(np.clip(np.floor(v - half + 0.5), 0, net.n_positions - 1)) for v in (y, x)]

    def attend(self, kind: str, index: int, mode: str, click=None, type_=None) -> dict:
        """The network's answer in one mode, with its maps (see the module docstring)."""
        net = self._trained()
        image, truth = self.image(kind, index)
        names = self.task()["names"]
        positions = types = None
        given: dict = {}
        if mode == "position":
            if click is None or type_ is not None:
                raise ValueError("position given takes a click (x, y) on the image, and no type")
            given = {"position": self.nearest_position(click), "click": [float(v) for v in click]}
            positions = np.array([given["position"]])
        elif mode == "type":
            if type_ is None or click is not None:
                raise ValueError("type given takes a type, and no click")
            if isinstance(type_, bool) or not isinstance(type_, int) or not 0 <= type_ < len(names):
                raise ValueError(f"type must be 0..{len(names) - 1} ({', '.join(names)}), got {type_!r}")
            given = {"type": type_, "type_name": names[type_]}
            types = np.array([type_])
        elif mode == "free":
            if click is not None or type_ is not None:
                raise ValueError("free viewing takes no click and no type")
        else:
            raise ValueError(f"mode must be 'free', 'position' or 'type', got {mode!r}")
        start = time.perf_counter()
        answer = net.respond(image[None], positions=positions, types=types)
        seconds = time.perf_counter() - start
        n_pos, depth, s = net.n_positions, net.v2_depth, net.object_size
        row, col = (int(v) for v in answer.positions[0])
        winner = int(answer.v2_winners[0])
        type_found = int(answer.types[0])
        return {
            "image": kind, "stimulus": index if kind == "stimulus" else None, "truth": truth, "mode": mode,
            "given": given,
            "attended": {"position": [row, col], "box": [row, col, row + s, col + s]},
            "type": type_found, "type_name": names[type_found],
            "v2_winner": {"neuron": winner, "position": [int(v) for v in divmod(winner // depth, n_pos)],
                          "depth": winner % depth, "weights": _rows(net.v2_.bottom_up_[winner].reshape(s, s))},
            "maps": {
                "v2": _rows(answer.v2[0].reshape(n_pos, n_pos, depth).max(axis=2)),
                "pp": _rows(answer.pp[0].reshape(net.pp_grid)),
                "it": _rows(answer.it[0].reshape(net.it_grid)),
                "pm": _rows(answer.pm[0].reshape(n_pos, n_pos)),
                "tm": [round(float(v), 5) for v in answer.tm[0]],
            },
            "seconds": seconds,
        }

    def _trained(self):
        if self.net is None:
            raise ValueError("the network is not trained yet: train it first")
        return self.net

    # -- state ----------------------------------------------------------------------------------------

    def _save(self) -> None:
        seen = None if self.net is None else int(self.net.n_samples_seen_)
        self.save_json("teach", {"scores": self.scores, "scored_samples": seen})

    def state(self) -> dict:
        task = self.task()
        net = self.net
        return super().state() | {
            "trained": net is not None, "epochs_trained": self.epochs_trained(),
            "samples_seen": 0 if net is None else int(net.n_samples_seen_), "scores": self.scores,
            "types": task["names"], "n_stimuli": len(task["test"][0]), "input_size": INPUT_SIZE,
            "object_size": OBJECT_SIZE, "n_positions": N_POSITIONS,
            "default_epochs": DEFAULT_EPOCHS, "max_epochs": MAX_EPOCHS, "upload": self.uploaded is not None,
        }

    def router(self):
        from fastapi import APIRouter

        from cortexdev.teach.workspace import read_upload as _read_body

        router = APIRouter()

        @router.post("/train")
        def train(body: Train):
            with self.access():
                return self.start_job("train", body.epochs * self.per_epoch(),
                                      lambda job: self.train(job, body.epochs, body.fresh)).as_dict()

        @router.get("/stimuli/{index}")
        def stimulus(index: int):
            with self.access(write=False):
                return self.describe(index)

        @router.get("/stimuli/{index}/image.png")
        def stimulus_image(index: int):
            with self.access(write=False):
                return Response(encode_png(self.stimulus(index)[0]), media_type="image/png")

        @router.get("/upload/image.png")
        def upload_image():
            with self.access(write=False):
                return Response(encode_png(self.image("upload")[0]), media_type="image/png")

        @router.post("/upload")
        async def upload(request: Request):
            declared = request.headers.get("content-type", "").split(";")[0].strip().lower()
            if declared and not declared.startswith(UPLOAD_TYPES):
                raise HTTPException(415, f"an upload is an image file (Content-Type image/...), got {declared!r}")
            data = await _read_body(request)
            with self.access():
                return self.upload(data)

        @router.post("/attend")
        def attend(body: Attend):
            with self.access(write=False):
                return self.attend(body.image, body.stimulus, body.mode, body.click, body.type)

        return router


@functools.lru_cache(maxsize=1)
def paper_task() -> dict:
    """The paper task, built once per process and shared read-only: objects, names, photographs, test stimuli."""
    from cortexdev.data import natural_images, paper_objects, where_what_stimuli

    objects, names = paper_objects(OBJECT_SIZE)
    test = where_what_stimuli(objects, natural_images("test"), input_size=INPUT_SIZE, rng=TEST_SEED)
    task = {"objects": objects, "names": names, "train": natural_images("train"), "test": test}
    for array in [objects, *task["train"], *test]:
        array.flags.writeable = False
    return task


def _rows(array: np.ndarray) -> list[list[float]]:
    """A 2-D array as rows of numbers for the page (5 decimals)."""
    return np.round(np.asarray(array, dtype=np.float64), 5).tolist()
