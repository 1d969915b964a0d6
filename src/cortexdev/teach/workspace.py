"""What every workspace of the teaching interface shares: one writer at a time, long work as a job, state on disk, images.

A :class:`Workspace` owns one network and what the teacher gave it. Every
request that reads or changes the network runs inside :meth:`Workspace.access`,
which holds the workspace's lock: two tabs that send at once are served one
after the other, never interleaved inside a learning step. Long work (training
on every label, a drive) is a :class:`Job` in a thread of its own; while one
runs, requests that would change the network are refused with 409 (:class:`Busy`),
and the job can be cancelled between its steps.

State is saved under ``--state DIR/<workspace>/``: networks with
:func:`cortexdev.io.save` (safetensors, no pickle), everything else as JSON,
each written atomically (a temporary file renamed over the old one), so a
server killed mid-save leaves the previous state, losing at most the step in
flight.
"""

from __future__ import annotations

import io as _io
import json
import re
import threading
import time
import traceback
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from cortexdev import io as model_io
from cortexdev._files import write_atomic

__all__ = [
    "Busy", "Cancelled", "Job", "NotAnImage", "NotFound", "Workspace", "decode_image", "encode_png", "read_upload",
    "MAX_UPLOAD_BYTES", "MAX_UPLOAD_PIXELS", "UPLOAD_FORMATS",
]

MAX_UPLOAD_BYTES = 8 * 1024 * 1024
"""Largest image upload, bytes."""
MAX_UPLOAD_PIXELS = 4096 * 4096
"""Largest image upload, pixels (width × height, read from the header before decoding)."""
UPLOAD_FORMATS = frozenset({"PNG", "JPEG", "GIF", "BMP", "TIFF", "WEBP"})
"""Image formats an upload may be in (as Pillow names them)."""

_NAME = re.compile(r"^[a-z][a-z0-9_]{0,39}$")


class Busy(RuntimeError):
    """The workspace is running a job (HTTP 409)."""


class NotAnImage(ValueError):
    """An upload that declares a Content-Type other than an image (HTTP 415)."""


class NotFound(LookupError):
    """No such frame, window, stimulus or job (HTTP 404)."""


class Cancelled(Exception):
    """Raised inside a job's function by :meth:`Job.step` once the job was cancelled."""


class Job:
    """Long work in a thread: progress ``done`` of ``total``, cancellable between steps.

    ``state`` is ``"running"``, ``"done"``, ``"cancelled"`` or ``"failed"``
    (``error`` then says why); ``result`` is what the function returned.
    """

    def __init__(self, kind: str, total: int):
        self.kind = kind
        self.total = int(total)
        self.done = 0
        self.state = "running"
        self.error: str | None = None
        self.result: Any = None
        self.started = time.time()
        self.finished: float | None = None
        self._cancel = threading.Event()
        self.thread: threading.Thread | None = None

    def step(self, n: int = 1) -> None:
        """Count ``n`` steps done; raise :class:`Cancelled` if the job was cancelled."""
        self.done += n
        if self._cancel.is_set():
            raise Cancelled()

    @property
    def cancelled(self) -> bool:
        return self._cancel.is_set()

    def cancel(self) -> None:
        self._cancel.set()

    def as_dict(self) -> dict:
        return {"kind": self.kind, "state": self.state, "done": self.done, "total": self.total, "error": self.error,
                "result": self.result, "seconds": (self.finished or time.time()) - self.started}


class Workspace:
    """Base of a workspace: ``name``, a lock, one job at a time, a state folder; subclasses add ``router()``."""

    name = "workspace"

    def __init__(self, state_dir: Path):
        if not _NAME.match(self.name):
            raise ValueError(f"workspace name must match {_NAME.pattern}, got {self.name!r}")
        self.dir = Path(state_dir) / self.name
        self.dir.mkdir(parents=True, exist_ok=True)
        self._lock = threading.RLock()
        self.job: Job | None = None

    # -- one writer at a time ---------------------------------------------------------------------------

    @contextmanager
    def access(self, write: bool = True, timeout: float = 30.0) -> Iterator[None]:
        """Hold the workspace's lock; with ``write``, refuse (:class:`Busy`) while a job runs."""
        if write and self.running():
            raise Busy(f"the {self.name} workspace is busy: a {self.job.kind} job is running (cancel it, or wait)")
        if not self._lock.acquire(timeout=timeout):
            raise Busy(f"the {self.name} workspace is busy (timed out waiting for the request before this one)")
        try:
            if write and self.running() and self.job.thread is not threading.current_thread():
                raise Busy(f"the {self.name} workspace is busy: a {self.job.kind} job is running (cancel it, or wait)")
            yield
        finally:
            self._lock.release()

    def running(self) -> bool:
        return self.job is not None and self.job.state == "running"

    def start_job(self, kind: str, total: int, work: Callable[[Job], Any]) -> Job:
        """Run ``work(job)`` in a thread; it calls ``job.step()`` as it goes. Refused while a job runs."""
        with self._lock:
            if self.running():
                raise Busy(f"the {self.name} workspace is busy: a {self.job.kind} job is running (cancel it, or wait)")
            job = Job(kind, total)
            self.job = job

        def target() -> None:
            try:
                job.result = work(job)
                job.state = "cancelled" if job.cancelled else "done"
            except Cancelled:
                job.state = "cancelled"
            except Exception as error:  # a failed job reports; the server stays up
                job.state = "failed"
                job.error = f"{type(error).__name__}: {error}"
                traceback.print_exc()
            finally:
                job.finished = time.time()

        job.thread = threading.Thread(target=target, name=f"teach-{self.name}-{kind}", daemon=True)
        job.thread.start()
        return job

    def job_status(self) -> dict:
        return {"state": "none"} if self.job is None else self.job.as_dict()

    def cancel_job(self) -> dict:
        if self.job is None:
            raise NotFound(f"the {self.name} workspace has no job to cancel")
        self.job.cancel()
        return self.job_status()

    # -- state on disk --------------------------------------------------------------------------------

    def _path(self, name: str, suffix: str) -> Path:
        if not _NAME.match(name):
            raise ValueError(f"state names must match {_NAME.pattern}, got {name!r}")
        return self.dir / f"{name}{suffix}"

    def save_model(self, name: str, model) -> None:
        model_io.save(model, self._path(name, ".safetensors"))

    def load_model(self, name: str):
        """The saved model, or None if there is none; a damaged file is set aside (``.bad``) and reported."""
        path = self._path(name, ".safetensors")
        if not path.exists():
            return None
        try:
            return model_io.load(path)
        except Exception as error:  # noqa: BLE001 - a damaged state file must not stop the server
            path.replace(path.with_suffix(".safetensors.bad"))
            print(f"teach: {path} could not be loaded ({type(error).__name__}: {error}); kept as .bad, starting fresh")
            return None

    def save_json(self, name: str, data) -> None:
        write_atomic(str(self._path(name, ".json")), json.dumps(data, indent=1).encode())

    def load_json(self, name: str, default):
        path = self._path(name, ".json")
        if not path.exists():
            return default
        try:
            return json.loads(path.read_text())
        except (OSError, ValueError) as error:
            path.replace(path.with_suffix(".json.bad"))
            print(f"teach: {path} could not be read ({error}); kept as .bad, starting fresh")
            return default

    def close(self) -> None:
        """Write what is pending; the server calls it when it stops (subclasses extend it)."""
        if self.running():
            self.job.cancel()

    def state(self) -> dict:
        """The workspace's summary for the page (subclasses extend it)."""
        return {"name": self.name, "job": self.job_status()}


# -- images ---------------------------------------------------------------------------------------------

def encode_png(image: np.ndarray) -> bytes:
    """PNG bytes of a grey (H, W) or RGB (H, W, 3) image, float in [0, 1] or uint8."""
    from PIL import Image

    array = np.asarray(image)
    if array.dtype != np.uint8:
        array = np.clip(np.nan_to_num(array.astype(np.float64)) * 255.0 + 0.5, 0, 255).astype(np.uint8)
    buffer = _io.BytesIO()
    Image.fromarray(array).save(buffer, format="PNG", compress_level=1)
    return buffer.getvalue()


def decode_image(data: bytes, *, grey: bool = True, max_bytes: int | None = None,
                 max_pixels: int | None = None) -> np.ndarray:
    """An uploaded image as float64 in [0, 1], (H, W) grey or (H, W, 3); ValueError on anything else.

    The size is checked before decoding (bytes, then the header's width ×
    height), and only the formats of :data:`UPLOAD_FORMATS` are decoded, by Pillow.
    ``max_bytes``/``max_pixels`` None: :data:`MAX_UPLOAD_BYTES`/:data:`MAX_UPLOAD_PIXELS`.
    """
    from PIL import Image, UnidentifiedImageError

    max_bytes = MAX_UPLOAD_BYTES if max_bytes is None else max_bytes
    max_pixels = MAX_UPLOAD_PIXELS if max_pixels is None else max_pixels
    if not isinstance(data, (bytes, bytearray)):
        raise TypeError(f"an upload must be bytes, got {type(data).__name__}")
    if len(data) == 0:
        raise ValueError("the upload is empty: send the image file as the request body")
    if len(data) > max_bytes:
        raise ValueError(f"the upload is {len(data)} bytes; at most {max_bytes} are accepted")
    try:
        with Image.open(_io.BytesIO(data)) as image:
            if image.format not in UPLOAD_FORMATS:
                raise ValueError(f"the upload is a {image.format} file; accepted: {', '.join(sorted(UPLOAD_FORMATS))}")
            width, height = image.size
            if width * height > max_pixels or width < 1 or height < 1:
                raise ValueError(f"the image is {width}×{height} pixels; at most {max_pixels} pixels are accepted")
            image.seek(0)
            converted = image.convert("L" if grey else "RGB")
            array = np.asarray(converted, dtype=np.float64) / 255.0
    except UnidentifiedImageError:
        raise ValueError("the upload is not an image Pillow can read "
                         f"(accepted: {', '.join(sorted(UPLOAD_FORMATS))})") from None
    except (OSError, SyntaxError, Image.DecompressionBombError) as error:
        raise ValueError(f"the image could not be decoded: {error}") from None
    return array


async def read_upload(request) -> bytes:
    """The request body, refused (ValueError) once it passes the upload limit; nothing more is read."""
    limit = MAX_UPLOAD_BYTES
    kind = request.headers.get("content-type", "application/octet-stream").split(";")[0].strip().lower()
    if not (kind.startswith("image/") or kind == "application/octet-stream"):
        raise NotAnImage(f"an upload must be an image (Content-Type image/...), got Content-Type {kind!r}")
    declared = request.headers.get("content-length")
    if declared is not None and declared.isdigit() and int(declared) > limit:
        raise ValueError(f"the upload is {declared} bytes; at most {limit} are accepted")
    chunks, size = [], 0
    async for chunk in request.stream():
        size += len(chunk)
        if size > limit:
            raise ValueError(f"the upload is over {limit} bytes; at most {limit} are accepted")
        chunks.append(chunk)
    return b"".join(chunks)
