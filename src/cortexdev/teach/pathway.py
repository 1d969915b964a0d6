"""Pathway workspace (§4.7.3): step through frames, label attention windows, train, test.

The dissertation's teacher "could move through the collected images in the
order of their sequence, provide a label to each radar window, train the
agent with current labels, or test the agent's current knowledge". Here:

- frames are the scene simulator's (:func:`cortexdev.pathway.scenes.scene_frames`,
  each with its radar windows) followed by the teacher's own uploaded
  images, on which the teacher draws the windows;
- labelling a window is a teach step: the label is stored and the
  :class:`~cortexdev.pathway.SensorimotorPathway` learns the window at once
  (``partial_fit``); a label never given before adds a motor neuron, a class,
  on the spot. Before it learns, the network's answer for the window is
  recorded: that is the accuracy so far, per class (prequential);
- "train" relearns every label given so far, in order, from a fresh network
  (a job: progress, cancel);
- "test" shows every window of a frame with the network's label and
  confidence, and the accuracy of the current network on every labelled
  window, per class.
"""

from __future__ import annotations

import functools
import hashlib
import json
import threading
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
from fastapi import Request, Response
from pydantic import BaseModel, Field

from cortexdev.teach.workspace import Job, NotFound, Workspace, decode_image, encode_png, read_upload

__all__ = ["PathwayWorkspace", "SceneChoice", "image_folder", "MAX_LABEL_LENGTH", "MAX_FRAME_SIDE"]

MAX_LABEL_LENGTH = 40
"""Longest class label, characters."""
MAX_FRAME_SIDE = 640
"""Uploaded frames larger than this (longer side, pixels) are shrunk to it."""
MAX_UPLOADS = 500
MAX_WINDOWS_PER_FRAME = 32


@dataclass(frozen=True)
class SceneChoice:
    """Which simulated scenes the workspace steps through (a small :class:`~cortexdev.pathway.scenes.SceneConfig`)."""

    n_environments: int = 2
    sequences_per_environment: int = 4
    seed: int = 0


class Label(BaseModel):
    """A teach step: label window ``window`` of frame ``frame``, and learn it unless ``learn`` is false."""

    frame: int
    window: int
    label: str = Field(max_length=MAX_LABEL_LENGTH)
    learn: bool = True


class Train(BaseModel):
    epochs: int = Field(1, ge=1, le=20)


class Box(BaseModel):
    box: list[float] = Field(min_length=4, max_length=4)


class PathwayWorkspace(Workspace):
    """The pathway workspace over ``state_dir/pathway``.

    ``scenes``: the simulated frames to step through; ``images``: a folder of
    the teacher's own images to step through instead, in file-name order (the
    teacher draws their windows); ``network``: keyword arguments of the
    :class:`~cortexdev.pathway.SensorimotorPathway` it teaches (None: the
    defaults; ``cortexdev.pathway.LITERAL``: the dissertation's 15×15
    pathway with sparse coding). Uploads follow either.
    """

    name = "pathway"

    def __init__(self, state_dir, scenes: SceneChoice = SceneChoice(), network: dict | None = None, images=None):
        super().__init__(state_dir)
        self.scenes = scenes
        self.network = _network_params(network)
        self.images = None if images is None else image_folder(images)
        source = asdict(scenes) if self.images is None else {"folder": [path.name for path in self.images]}
        saved = self.load_json("teach", {})
        if saved.get("scenes", source) != source:
            saved = {"generation": self._unused_generation()}  # labels of other frames do not apply to these
        self.source = source
        if saved.get("network", self.network) != self.network:  # another network: the labels stay, it relearns them
            saved = {key: value for key, value in saved.items() if key not in ("log", "generation")}
            saved["generation"] = self._unused_generation()
        self.labels: list[dict] = list(saved.get("labels", []))
        self.uploads: list[dict] = list(saved.get("uploads", []))
        self.drawn: dict[str, list] = dict(saved.get("drawn", {}))
        self.seen: dict[str, list[int]] = dict(saved.get("seen", {}))
        self.generation = int(saved.get("generation", 0))
        self.log: list[list] = [list(entry) for entry in saved.get("log", [])]
        self._frames: list[dict] | None = None
        self._timer: threading.Timer | None = None
        self._checkpointing = threading.Lock()
        self.notice: str | None = None
        self.net = None
        self._restore()

    # -- frames ---------------------------------------------------------------------------------------

    def frames(self) -> list[dict]:
        """Scene frames (with radar windows) then uploads (with drawn windows); built on first use."""
        if self._frames is None:
            if self.images is not None:
                frames, skipped = [], []
                for i, path in enumerate(self.images):
                    try:
                        frames.append(_folder_frame(path, i))
                    except ValueError as error:  # one bad file does not stop the others
                        skipped.append(str(error))
                        frames.append({"source": "folder", "image": np.full((8, 8), 128, np.uint8), "boxes": [],
                                       "truth": [], "sequence": i, "t": 0, "file": path.name})
                self.notice = f"{len(skipped)} images could not be read (shown grey): {'; '.join(skipped)[:300]}" \
                    if skipped else None
            else:
                try:
                    frames = [dict(frame) for frame in _scene_frames(self.scenes)]
                    self.notice = None
                except FileNotFoundError as error:  # the simulator draws Fashion-MNIST objects
                    frames = []
                    self.notice = f"no simulated scenes ({error}); upload your own images instead"
            for upload in self.uploads:
                image = decode_image((self.dir / "uploads" / upload["file"]).read_bytes())
                frames.append({"source": "upload", "image": _to_uint8(image), "boxes": [], "truth": [],
                               "sequence": -1, "t": 0, "file": upload["file"]})
            self._frames = frames
        return self._frames

    def frame(self, index: int) -> dict:
        frames = self.frames()
        if not isinstance(index, int) or not 0 <= index < len(frames):
            raise NotFound(f"no frame {index!r}: frames are 0..{len(frames) - 1}")
        return frames[index]

    def boxes(self, index: int) -> list[list[float]]:
        """The windows of frame ``index``: its radar windows, then those the teacher drew."""
        return self.frame(index)["boxes"] + self.drawn.get(str(index), [])

    def window(self, index: int, window: int) -> np.ndarray:
        """Window ``window`` of frame ``index``, cut and normalised to 56×56 in [0, 1]."""
        from cortexdev.pathway.attention import cut_window

        boxes = self.boxes(index)
        if not isinstance(window, int) or not 0 <= window < len(boxes):
            raise NotFound(f"frame {index} has no window {window!r}: windows are 0..{len(boxes) - 1}")
        return cut_window(self.frame(index)["image"].astype(np.float64) / 255.0, boxes[window])

    def describe(self, index: int) -> dict:
        frame = self.frame(index)
        taught = {entry["window"]: entry["label"] for entry in self.labels if entry["frame"] == index}
        return {
            "index": index, "n_frames": len(self.frames()), "source": frame["source"], "sequence": frame["sequence"],
            "t": frame["t"], "height": int(frame["image"].shape[0]), "width": int(frame["image"].shape[1]),
            "windows": [{"window": j, "box": [float(v) for v in box], "label": taught.get(j),
                         "truth": frame["truth"][j] if j < len(frame["truth"]) else None}
                        for j, box in enumerate(self.boxes(index))],
        }

    def frame_png(self, index: int) -> bytes:
        return encode_png(self.frame(index)["image"])

    def window_png(self, index: int, window: int) -> bytes:
        return encode_png(self.window(index, window))

    # -- teaching -------------------------------------------------------------------------------------

    def _network(self):
        from cortexdev.pathway import SensorimotorPathway

        return SensorimotorPathway(**{key: tuple(v) if isinstance(v, list) else v for key, v in self.network.items()})

    def teach(self, index: int, window: int, label, learn: bool = True) -> dict:
        """Store a label for a window and (``learn``) learn the window at once; returns the answer before learning."""
        label = _check_label(label)
        x = self.window(index, window).reshape(1, -1)
        before = None
        if self.net is not None and hasattr(self.net, "classes_"):
            before = self._answer(x)[0]
            if label in self.net.classes_.tolist():
                counts = self.seen.setdefault(label, [0, 0])
                counts[0] += 1
                counts[1] += int(before["predicted"] == label)
        if learn:
            net = self.net if self.net is not None else self._network()
            net.partial_fit(x, np.array([label]))
            self.net = net
            self.log.append([index, window, label])
        self.labels = [e for e in self.labels if (e["frame"], e["window"]) != (index, window)]
        self.labels.append({"frame": index, "window": window, "label": label})
        self._save()
        if learn:
            self._schedule_checkpoint()
        return {"frame": index, "window": window, "label": label, "learned": learn, "before": before,
                "classes": self.classes(), "n_labels": len(self.labels)}

    def train(self, job: Job, epochs: int) -> dict:
        """Relearn every label given so far, in order, ``epochs`` times, from a fresh network (run as a job)."""
        entries = list(self.labels)
        X = np.array([self.window(e["frame"], e["window"]).ravel() for e in entries])
        y = np.array([e["label"] for e in entries])
        net = self._network()
        chunk = 16
        for _ in range(epochs):
            for start in range(0, len(X), chunk):
                with self.access(write=False):
                    net.partial_fit(X[start:start + chunk], y[start:start + chunk], classes=np.unique(y))
                job.step(len(X[start:start + chunk]))
        with self.access(write=False):
            self._replace(net, [[e["frame"], e["window"], e["label"]] for e in entries] * epochs)
        return {"samples": len(X) * epochs, "classes": self.classes()}

    def test(self, index: int) -> dict:
        """The network's label and confidence for every window of a frame, and its accuracy on every label given."""
        frame = self.describe(index)
        if self.net is None or not hasattr(self.net, "classes_"):
            raise ValueError("the network has learned nothing yet: label a window first")
        X = np.array([self.window(index, w["window"]).ravel() for w in frame["windows"]]).reshape(-1, 56 * 56)
        answers = self._answer(X) if len(X) else []
        for window, answer in zip(frame["windows"], answers):
            window.update(answer)
        return {"frame": frame, "accuracy": self.accuracy()}

    def accuracy(self) -> dict:
        """Per class: the current network on every labelled window, and the answers before each teach step."""
        per_class: dict[str, dict] = {}
        if self.labels and self.net is not None and hasattr(self.net, "classes_"):
            X = np.array([self.window(e["frame"], e["window"]).ravel() for e in self.labels])
            predicted = self.net.predict(X)
            for entry, guess in zip(self.labels, predicted):
                row = per_class.setdefault(entry["label"], {"labelled": 0, "correct": 0})
                row["labelled"] += 1
                row["correct"] += int(guess == entry["label"])
        for row in per_class.values():
            row["accuracy"] = row["correct"] / row["labelled"]
        prequential = {label: {"answered": n, "correct": c, "accuracy": c / n if n else None}
                       for label, (n, c) in self.seen.items()}
        total = sum(r["labelled"] for r in per_class.values())
        return {"per_class": per_class, "overall": sum(r["correct"] for r in per_class.values()) / total if total else None,
                "before_learning": prequential}

    def _answer(self, X: np.ndarray) -> list[dict]:
        proba = self.net.predict_proba(X)
        best = np.argmax(proba, axis=1)
        return [{"predicted": str(self.net.classes_[b]), "confidence": float(p[b])} for b, p in zip(best, proba)]

    def classes(self) -> list[str]:
        return [] if self.net is None or not hasattr(self.net, "classes_") else [str(c) for c in self.net.classes_]

    def reset(self) -> dict:
        self.labels, self.seen = [], {}
        self._replace(None, [])
        return self.state()

    # -- the teacher's own images -----------------------------------------------------------------------

    def upload(self, data: bytes) -> dict:
        """Add an image as a frame (stored under a name made from its content, never the client's)."""
        from skimage.transform import rescale

        if len(self.uploads) >= MAX_UPLOADS:
            raise ValueError(f"the workspace holds {MAX_UPLOADS} uploads already")
        image = decode_image(data)
        side = max(image.shape)
        if side > MAX_FRAME_SIDE:
            image = np.clip(rescale(image, MAX_FRAME_SIDE / side, anti_aliasing=True), 0.0, 1.0)
        if min(image.shape) < 8:
            raise ValueError(f"the image is {image.shape[1]}×{image.shape[0]} pixels; frames need at least 8×8")
        png = encode_png(image)
        name = hashlib.sha256(png).hexdigest()[:20] + ".png"
        folder = self.dir / "uploads"
        folder.mkdir(exist_ok=True)
        from cortexdev._files import write_atomic

        write_atomic(str(folder / name), png)
        self.uploads.append({"file": name})
        frames = self.frames()
        frames.append({"source": "upload", "image": _to_uint8(image), "boxes": [], "truth": [], "sequence": -1, "t": 0,
                       "file": name})
        self._save()
        return self.describe(len(frames) - 1)

    def draw(self, index: int, box) -> dict:
        """Add a window (top, bottom, left, right, pixels) to a frame."""
        frame = self.frame(index)
        box = _check_box(box, frame["image"].shape)
        if len(self.boxes(index)) >= MAX_WINDOWS_PER_FRAME:
            raise ValueError(f"frame {index} holds {MAX_WINDOWS_PER_FRAME} windows already")
        self.drawn.setdefault(str(index), []).append(box)
        self._save()
        return self.describe(index)

    # -- state ----------------------------------------------------------------------------------------

    # A teach step writes the small JSON state (labels, and the log of what the
    # network learned, in order) at once; the network itself (tens of MB at the
    # default size) is checkpointed a moment later, as ``net_g<generation>_<n>``
    # after n log entries. On start the newest checkpoint of the generation is
    # loaded and the log entries after it are learned again, which gives the same
    # network (a sample at a time, deterministic). So a killed server loses at
    # most the step in flight, and a step costs no multi-MB write.

    def _save(self) -> None:
        self.save_json("teach", {"scenes": self.source, "labels": self.labels, "uploads": self.uploads,
                                 "drawn": self.drawn, "seen": self.seen, "generation": self.generation,
                                 "network": self.network,
                                 "log": self.log})

    def _checkpoints(self, generation: int) -> dict[int, Path]:
        found = {}
        for path in self.dir.glob(f"net_g{generation}_*.safetensors"):
            tail = path.name[len(f"net_g{generation}_"):-len(".safetensors")]
            if tail.isdigit():
                found[int(tail)] = path
        return found

    def _unused_generation(self) -> int:
        """A generation no checkpoint on disk belongs to (after the frames or the network changed)."""
        used = [int(p.name[5:].split("_")[0]) for p in self.dir.glob("net_g*_*.safetensors")
                if p.name[5:].split("_")[0].isdigit()]
        return max(used, default=-1) + 1

    def checkpoint(self) -> None:
        """Save the network now (as ``net_g<generation>_<entries learned>``) and drop older checkpoints.

        The network is copied under the lock and written outside it, so teach
        steps go on while the (multi-MB) file is written.
        """
        import copy

        with self._checkpointing:
            with self.access(write=False):
                if self._timer is not None:
                    self._timer.cancel()
                    self._timer = None
                n, generation = len(self.log), self.generation
                if self.net is None or n in self._checkpoints(generation):
                    return
                snapshot = copy.deepcopy(self.net)
            self.save_model(f"net_g{generation}_{n}", snapshot)
            with self.access(write=False):
                for old, path in self._checkpoints(generation).items():
                    if old != n and (generation != self.generation or old < n):
                        path.unlink(missing_ok=True)

    def _schedule_checkpoint(self, delay: float = 2.0) -> None:
        if self._timer is None:
            self._timer = threading.Timer(delay, self.checkpoint)
            self._timer.daemon = True
            self._timer.start()

    def _replace(self, net, log: list[list]) -> None:
        """A new network (trained, or None after a reset) with its log: a new generation, saved at once."""
        generation = self.generation + 1
        if net is not None:
            self.save_model(f"net_g{generation}_{len(log)}", net)
        old = self.generation
        self.net, self.log, self.generation = net, log, generation
        self._save()
        for path in self._checkpoints(old).values():
            path.unlink(missing_ok=True)

    def _restore(self) -> None:
        """The newest loadable checkpoint of this generation, then the log entries after it learned again."""
        done = 0
        for n, path in sorted(self._checkpoints(self.generation).items(), reverse=True):
            if n > len(self.log):
                continue
            net = self.load_model(path.name[:-len(".safetensors")])
            if net is not None:
                self.net, done = net, n
                break
        if done < len(self.log):
            net = self.net if self.net is not None else self._network()
            for index, window, label in self.log[done:]:
                net.partial_fit(self.window(index, window).reshape(1, -1), np.array([label]))
            self.net = net
            self.checkpoint()

    def close(self) -> None:
        """Checkpoint what is pending (the server calls this when it stops)."""
        super().close()
        self.checkpoint()

    def state(self) -> dict:
        frames = self.frames()
        return super().state() | {
            "n_frames": len(frames), "n_scene_frames": sum(f["source"] == "scene" for f in frames),
            "n_labels": len(self.labels), "classes": self.classes(), "notice": self.notice,
            "neurons": 0 if self.net is None or not hasattr(self.net, "layer2_") else int(self.net.storage_elements),
            "accuracy": self.accuracy(),
        }

    def router(self):
        from fastapi import APIRouter
        router = APIRouter()

        @router.get("/frames/{index}")
        def frame(index: int):
            with self.access(write=False):
                return self.describe(index)

        @router.get("/frames/{index}/image.png")
        def frame_image(index: int):
            with self.access(write=False):
                return Response(self.frame_png(index), media_type="image/png")

        @router.get("/frames/{index}/windows/{window}.png")
        def window_image(index: int, window: int):
            with self.access(write=False):
                return Response(self.window_png(index, window), media_type="image/png")

        @router.post("/label")
        def label(body: Label):
            with self.access():
                return self.teach(body.frame, body.window, body.label, body.learn)

        @router.post("/train")
        def train(body: Train):
            with self.access():
                if not self.labels:
                    raise ValueError("no labels yet: label a window first")
                total = len(self.labels) * body.epochs
                return self.start_job("train", total, lambda job: self.train(job, body.epochs)).as_dict()

        @router.post("/test/{index}")
        def test(index: int):
            with self.access(write=False):
                return self.test(index)

        @router.post("/frames/{index}/windows")
        def draw(index: int, body: Box):
            with self.access():
                return self.draw(index, body.box)

        @router.post("/upload")
        async def upload(request: Request):
            data = await read_upload(request)
            with self.access():
                return self.upload(data)

        @router.post("/reset")
        def reset():
            with self.access():
                return self.reset()

        return router


def _network_params(network) -> dict:
    """``network`` (SensorimotorPathway keyword arguments, JSON-able: the workspace saves them) checked."""
    from cortexdev.pathway import SensorimotorPathway

    if network is None:
        return {}
    if not isinstance(network, dict):
        raise TypeError(f"network must be a dict of SensorimotorPathway arguments, got {type(network).__name__}")
    params = {key: list(value) if isinstance(value, tuple) else value for key, value in network.items()}
    json.dumps(params)  # TypeError if a value cannot be saved with the labels
    SensorimotorPathway(**network)  # TypeError on an unknown argument
    return params


IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".gif", ".tif", ".tiff", ".webp")
"""Files of an ``images`` folder that are frames (others are left alone)."""
MAX_FOLDER_IMAGES = 5000


def image_folder(folder) -> list[Path]:
    """The image files of ``folder`` in name order; ValueError if it is not a folder or holds none."""
    folder = Path(folder)
    if not folder.is_dir():
        raise ValueError(f"images must be a folder of images, got {folder} (not a folder)")
    paths = sorted(p for p in folder.iterdir() if p.is_file() and p.suffix.lower() in IMAGE_SUFFIXES)
    if not paths:
        raise ValueError(f"the folder {folder} holds no images ({', '.join(IMAGE_SUFFIXES)})")
    if len(paths) > MAX_FOLDER_IMAGES:
        raise ValueError(f"the folder {folder} holds {len(paths)} images; at most {MAX_FOLDER_IMAGES} are taken")
    return paths


def _folder_frame(path: Path, index: int) -> dict:
    """One image of the folder as a frame: grey, at most MAX_FRAME_SIDE pixels, decoded within the upload limits."""
    from skimage.transform import rescale

    try:
        image = decode_image(path.read_bytes())
    except ValueError as error:
        raise ValueError(f"{path.name}: {error}") from None
    side = max(image.shape)
    if side > MAX_FRAME_SIDE:
        image = np.clip(rescale(image, MAX_FRAME_SIDE / side, anti_aliasing=True), 0.0, 1.0)
    return {"source": "folder", "image": _to_uint8(image), "boxes": [], "truth": [], "sequence": index, "t": 0,
            "file": path.name}


@functools.lru_cache(maxsize=4)
def _scene_frames(scenes: SceneChoice) -> tuple[dict, ...]:
    """The simulator's frames that hold a window, as the workspace shows them (read-only; cached)."""
    from cortexdev.pathway.scenes import SceneConfig, scene_frames

    config = SceneConfig(n_environments=scenes.n_environments,
                         sequences_per_environment=scenes.sequences_per_environment, seed=scenes.seed)
    names = [name for name, _ in config.classes]
    frames = []
    for shot in scene_frames(config):
        if len(shot["kept"]) == 0:
            continue
        image = _to_uint8(shot["frame"])
        image.flags.writeable = False
        frames.append({"source": "scene", "image": image, "boxes": shot["boxes"].tolist(),
                       "truth": [names[shot["label"]] if k == 0 else None for k in shot["kept"]],
                       "sequence": int(shot["sequence"]), "t": int(shot["t"])})
    return tuple(frames)


def _to_uint8(image: np.ndarray) -> np.ndarray:
    return np.clip(np.asarray(image, dtype=np.float64) * 255.0 + 0.5, 0, 255).astype(np.uint8)


def _check_label(label) -> str:
    if not isinstance(label, str):
        raise TypeError(f"a label must be a string, got {type(label).__name__}")
    label = label.strip()
    if not label or len(label) > MAX_LABEL_LENGTH or not label.isprintable():
        raise ValueError(f"a label must be 1 to {MAX_LABEL_LENGTH} printable characters, got {label!r:.60}")
    return label


def _check_box(box, shape) -> list[float]:
    values = [float(v) for v in box]
    if len(values) != 4 or not all(np.isfinite(values)):
        raise ValueError(f"a window box is 4 finite numbers (top, bottom, left, right), got {box!r:.80}")
    top, bottom, left, right = values
    rows, cols = shape
    if not (0 <= top < bottom <= rows and 0 <= left < right <= cols) or bottom - top < 4 or right - left < 4:
        raise ValueError(f"window box (top, bottom, left, right) = {tuple(values)} must lie inside the {rows}×{cols} "
                         "frame, at least 4 pixels each way")
    return values
