"""The teaching interface's web application: the page, the workspaces' APIs, the token, errors as 4xx.

:func:`create_app` builds the ASGI application (FastAPI); :func:`serve` runs
it with uvicorn. Every route of a workspace is under ``/api/<workspace>/``;
the page and its scripts are served from the package (``teach/static``), so
nothing is fetched from the internet.

Security: with a token (required by :func:`serve` for any host but the
loopback one), every request must carry it: the ``Authorization: Bearer``
header, the ``X-Teach-Token`` header, or the cookie that the page gets when it
is first opened as ``/?token=...``. Compared in constant time.

Every response carries ``Server-Timing: app;dur=<ms>``, the server's time for
the request (what ``benchmarks/bench_teach.py`` reads).
"""

from __future__ import annotations

import hmac
import secrets
import time
from contextlib import asynccontextmanager
from pathlib import Path

__all__ = ["create_app", "serve", "LOOPBACK", "TOKEN_COOKIE", "WORKSPACES"]

LOOPBACK = ("127.0.0.1", "localhost", "::1")
"""Hosts that may be served without a token."""
TOKEN_COOKIE = "cortexdev_teach_token"
STATIC = Path(__file__).with_name("static")
_STATIC_FILES = {"teach.js": "text/javascript", "teach.css": "text/css", "pathway.js": "text/javascript",
                 "navigation.js": "text/javascript", "wwn.js": "text/javascript"}


WORKSPACES = {"pathway": "cortexdev.teach.pathway:PathwayWorkspace",
              "navigation": "cortexdev.teach.navigation:NavigationWorkspace",
              "wwn": "cortexdev.teach.wwn:WhereWhatWorkspace"}
"""Workspace name: its class (imported only when it is built)."""


def _workspaces(state_dir: Path, names, options):
    import importlib

    unknown = sorted((set(names) | set(options)) - set(WORKSPACES))
    if unknown:
        raise ValueError(f"unknown workspaces {unknown}; known: {sorted(WORKSPACES)}")
    built = {}
    for name in names:
        module, cls = WORKSPACES[name].split(":")
        built[name] = getattr(importlib.import_module(module), cls)(state_dir, **options.get(name, {}))
    return built


def create_app(state_dir, token: str | None = None, workspaces=("pathway", "navigation", "wwn"), options=None):
    """The ASGI application over the state folder ``state_dir`` (created if missing).

    ``token``: None serves every request; a string requires it on every request.
    ``workspaces``: which workspaces to build (all three by default).
    ``options``: per workspace name, keyword arguments of its class (e.g.
    ``{"pathway": {"scenes": SceneChoice(1, 2)}}``).
    """
    from fastapi import FastAPI, Request
    from fastapi.exceptions import RequestValidationError
    from fastapi.responses import HTMLResponse, JSONResponse, Response

    from cortexdev.teach.workspace import Busy, NotAnImage, NotFound

    if token is not None and (not isinstance(token, str) or len(token) < 8):
        raise ValueError("token must be a string of at least 8 characters")
    state_dir = Path(state_dir)
    state_dir.mkdir(parents=True, exist_ok=True)
    built = _workspaces(state_dir, workspaces, dict(options or {}))

    @asynccontextmanager
    async def lifespan(app):
        yield
        for workspace in built.values():
            workspace.close()

    app = FastAPI(title="cortexdev teach", docs_url=None, redoc_url=None, openapi_url=None, lifespan=lifespan)
    app.state.workspaces = built

    @app.middleware("http")
    async def check_token(request: Request, call_next):
        start = time.perf_counter()
        if token is not None:
            given = _given_token(request)
            if given is None or not hmac.compare_digest(given.encode(), token.encode()):
                return JSONResponse({"detail": "a valid token is required (open the address the server printed)"},
                                    status_code=401)
        response = await call_next(request)
        if token is not None and request.query_params.get("token") is not None:
            response.set_cookie(TOKEN_COOKIE, token, httponly=True, samesite="strict")
        response.headers["Server-Timing"] = f"app;dur={1000 * (time.perf_counter() - start):.3f}"
        return response

    def answer_with(status: int):
        async def handler(request: Request, error: Exception):
            return JSONResponse({"detail": str(error)}, status_code=status)

        return handler

    # The most specific class wins (NotAnImage is a ValueError): what each error means to the client.
    for error_type, status in ((NotAnImage, 415), (ValueError, 400), (TypeError, 400), (Busy, 409), (NotFound, 404)):
        app.add_exception_handler(error_type, answer_with(status))

    @app.exception_handler(RequestValidationError)
    async def invalid(request: Request, error: RequestValidationError):
        parts = []
        for item in error.errors():
            where = ".".join(str(p) for p in item.get("loc", ()) if p != "body")
            parts.append(f"{where}: {item.get('msg')}" if where else str(item.get("msg")))
        return JSONResponse({"detail": "; ".join(parts) or "invalid request"}, status_code=422)

    @app.get("/", response_class=HTMLResponse)
    def page():
        return HTMLResponse((STATIC / "index.html").read_text(encoding="utf-8"))

    @app.get("/static/{name}")
    def static(name: str):
        if name not in _STATIC_FILES:  # a fixed list: no path from the request reaches the file system
            raise NotFound(f"no static file {name!r}")
        return Response((STATIC / name).read_bytes(), media_type=_STATIC_FILES[name])

    @app.get("/api/workspaces")
    def list_workspaces():
        return {"workspaces": sorted(built)}

    for name, workspace in built.items():
        app.include_router(workspace.router(), prefix=f"/api/{name}")
        _job_routes(app, name, workspace)
    return app


def _job_routes(app, name: str, workspace) -> None:
    @app.get(f"/api/{name}/job", name=f"{name}_job")
    def job():
        return workspace.job_status()

    @app.post(f"/api/{name}/job/cancel", name=f"{name}_cancel")
    def cancel():
        return workspace.cancel_job()

    @app.get(f"/api/{name}/state", name=f"{name}_state")
    def state():
        with workspace.access(write=False):
            return workspace.state()


def _given_token(request) -> str | None:
    header = request.headers.get("authorization", "")
    if header.lower().startswith("bearer "):
        return header[7:].strip()
    for value in (request.headers.get("x-teach-token"), request.query_params.get("token"),
                  request.cookies.get(TOKEN_COOKIE)):
        if value:
            return value
    return None


def serve(host: str = "127.0.0.1", port: int = 8000, state_dir="teach-state", token: str | None = None,
          echo=print, images=None) -> None:
    """Run the application with uvicorn until interrupted. Any host but the loopback one gets a token.

    ``images``: a folder of the teacher's own images for the pathway workspace
    to step through instead of the simulator's scenes.
    """
    import uvicorn

    if host not in LOOPBACK and token is None:
        token = secrets.token_urlsafe(24)
    options = {} if images is None else {"options": {"pathway": {"images": images}}}
    app = create_app(state_dir, token=token, **options)
    shown = f"[{host}]" if ":" in host else host
    address = f"http://{shown}:{port}/" + (f"?token={token}" if token else "")
    echo(f"cortexdev teach: state in {Path(state_dir).resolve()}; open {address}")
    uvicorn.run(app, host=host, port=port, log_level="warning")
