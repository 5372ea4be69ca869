"""The review app's web server: a FastAPI (ASGI) app with a small JSON API and a static page.

Read endpoints (no token needed; the server binds to 127.0.0.1 and checks the Host header)::

    GET  /                                  the page (static/index.html)
    GET  /static/<file>                     app.js, style.css
    GET  /api/session                       sizes, action names and bounds, progress, resume row
    GET  /api/flagged?offset=0&limit=500    the review order (frames), compact columns (paginated)
    GET  /api/queue?offset=0&limit=500      the review queue (segments and loose flagged frames)
    GET  /api/items/<i>                     one queue item: kind, episode, rows, score
    GET  /api/corrections                   every stored decision, compact columns
    GET  /api/changes?since=<journal id>    journal entries after an id (other tabs' writes)
    GET  /api/frames/<row>                  one frame: controls, scores, neighbours, decision
    GET  /api/frames/<row>/image.png        its image (or a plot of its state), read on demand
    GET  /api/episodes/<e>                  an episode's rows and flagged frames
    GET  /api/episodes/<e>/path.png?mark=t  its gripper path, flagged frames circled, t marked

Write endpoints (header ``X-Review-Token: <the token printed in the URL>``; optional
``X-Review-Client: <tab id>``, stored in the journal)::

    POST   /api/corrections                 {"episode": e, "frame": t, "decision":
                                             "correct" | "remove" | "keep", "action": [..] | null,
                                             "request": "<id>" (optional)}
    POST   /api/corrections/batch           {"items": [the same, or "decision": null to undo]}:
                                             one transaction, all or none (a segment's frames)
    DELETE /api/corrections/<e>/<t>?request=<id>   undo a frame back to "not reviewed"

``request`` is the writer's id for one write: a write retried with the same id (its answer was
lost, say, when the server was killed) is answered as before and not made twice. The token is
kept in the corrections database, so a restarted server accepts the pages opened before.

Every refusal is a 4xx answer ``{"error": "<what is wrong and what to send>"}`` (with ``"item":
i`` naming a batch's bad item) and changes nothing. Corrections reach the SQLite file (fsync'd)
before the answer is sent.
"""

from __future__ import annotations

import hmac
import json
import socket
from collections.abc import Callable
from importlib import resources
from pathlib import Path
from typing import Annotated, Any, Literal

from fastapi import Depends, FastAPI, Query, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import FileResponse, JSONResponse, Response
from fastapi.staticfiles import StaticFiles
from pydantic import (
    BaseModel,
    ConfigDict,
    StrictFloat,
    StrictInt,
    StringConstraints,
    ValidationError,
)
from starlette.concurrency import run_in_threadpool
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.middleware.trustedhost import TrustedHostMiddleware

from demosift.errors import ConfigError
from demosift.review.session import ReviewRequestError, ReviewSession

MAX_BODY_BYTES = 16 * 1024
MAX_BATCH_BYTES = 256 * 1024
BATCH_PATH = "/api/corrections/batch"
TOKEN_HEADER = "X-Review-Token"
CLIENT_HEADER = "X-Review-Client"
LOOPBACK_HOSTS = ("127.0.0.1", "localhost", "::1", "[::1]")
IMAGE_CACHE = "private, max-age=86400"
STATIC_DIR = Path(str(resources.files("demosift.review") / "static"))
CSP = (
    "default-src 'self'; img-src 'self' data:; style-src 'self'; script-src 'self'; "
    "connect-src 'self'; frame-ancestors 'none'; base-uri 'none'; form-action 'none'"
)


RequestId = Annotated[str, StringConstraints(min_length=1, max_length=64)]


class CorrectionBody(BaseModel):
    """The body of ``POST /api/corrections``."""

    model_config = ConfigDict(extra="forbid")

    episode: StrictInt
    frame: StrictInt
    decision: Literal["correct", "remove", "keep"]
    action: list[StrictFloat | StrictInt] | None = None
    request: RequestId | None = None


class BatchItem(BaseModel):
    """One decision of ``POST /api/corrections/batch`` (``decision`` null forgets the frame)."""

    model_config = ConfigDict(extra="forbid")

    episode: StrictInt
    frame: StrictInt
    decision: Literal["correct", "remove", "keep"] | None
    action: list[StrictFloat | StrictInt] | None = None
    request: RequestId | None = None


class BatchBody(BaseModel):
    """The body of ``POST /api/corrections/batch``."""

    model_config = ConfigDict(extra="forbid")

    items: list[BatchItem]


def _error(status: int, message: str, item: int | None = None) -> JSONResponse:
    body: dict[str, Any] = {"error": message}
    if item is not None:
        body["item"] = item
    return JSONResponse(body, status_code=status)


def _describe_validation(errors: list[dict[str, Any]]) -> str:
    found: dict[str, str] = {}
    for err in errors:
        loc = [str(p) for p in err.get("loc", ()) if p != "body"]
        if loc and loc[-1] in ("float", "int"):  # one member of a number union: say "number"
            loc, msg = loc[:-1], "Input should be a number"
        else:
            msg = err.get("msg", "invalid")
        found.setdefault(".".join(loc) or "body", msg)
    return "; ".join(f"{where}: {msg}" for where, msg in list(found.items())[:5])


def _reject_constant(name: str) -> Any:
    raise ValueError(f"{name} is not a number JSON allows")


class _BodyLimit:
    """Pure ASGI middleware: refuse request bodies over ``limit`` bytes with 413.

    ``limits`` gives other limits for some paths (a batch of decisions is larger).
    """

    def __init__(self, app: Any, limit: int, limits: dict[str, int] | None = None) -> None:
        self.app, self.default, self.limits = app, limit, dict(limits or {})

    async def __call__(self, scope: dict, receive: Callable, send: Callable) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        limit = self.limits.get(scope.get("path", ""), self.default)
        length = dict(scope.get("headers") or []).get(b"content-length")
        if length is not None and (not length.isdigit() or int(length) > limit):
            response = _error(413, f"request body over {limit} bytes")
            await response(scope, receive, send)
            return
        seen = 0

        async def limited_receive() -> dict:
            nonlocal seen
            message = await receive()
            seen += len(message.get("body", b""))
            if seen > limit:
                raise ReviewRequestError(f"request body over {limit} bytes", 413)
            return message

        await self.app(scope, limited_receive, send)


def create_app(
    session: ReviewSession,
    *,
    token: str | None = None,
    allowed_hosts: list[str] | None = None,
) -> FastAPI:
    """Build the ASGI app serving ``session``.

    Parameters
    ----------
    session
        What is reviewed (dataset, scores, corrections store).
    token
        The secret write requests must carry; when None, the one kept in the corrections
        database (created on first use), so a restarted server accepts open pages
        (``app.state.token``).
    allowed_hosts
        Host header values accepted (guards against DNS rebinding); default the loopback names.
        ``["*"]`` accepts any (when serving on another interface on purpose).
    """
    app = FastAPI(title="demosift review", docs_url=None, redoc_url=None, openapi_url=None)
    app.state.session = session
    app.state.token = token or session.store.secret()
    app.add_middleware(TrustedHostMiddleware, allowed_hosts=allowed_hosts or list(LOOPBACK_HOSTS))
    app.add_middleware(_BodyLimit, limit=MAX_BODY_BYTES, limits={BATCH_PATH: MAX_BATCH_BYTES})

    @app.exception_handler(ReviewRequestError)
    async def _review_error(request: Request, exc: ReviewRequestError) -> JSONResponse:
        return _error(exc.status, str(exc), exc.item)

    @app.exception_handler(RequestValidationError)
    async def _validation_error(request: Request, exc: RequestValidationError) -> JSONResponse:
        return _error(422, f"invalid request: {_describe_validation(list(exc.errors()))}")

    @app.exception_handler(StarletteHTTPException)
    async def _http_error(request: Request, exc: StarletteHTTPException) -> JSONResponse:
        detail = exc.detail if isinstance(exc.detail, str) else "request refused"
        if exc.status_code == 404 and detail == "Not Found":
            detail = f"no such page or file: {request.url.path}"
        return _error(exc.status_code, detail)

    @app.middleware("http")
    async def _headers(request: Request, call_next: Callable) -> Response:
        response = await call_next(request)
        response.headers.setdefault("X-Content-Type-Options", "nosniff")
        response.headers.setdefault("Referrer-Policy", "no-referrer")
        if response.headers.get("content-type", "").startswith("text/html"):
            response.headers["Content-Security-Policy"] = CSP
        if request.url.path.startswith("/api/") and "Cache-Control" not in response.headers:
            response.headers["Cache-Control"] = "no-store"
        return response

    def require_token(request: Request) -> str:
        sent = request.headers.get(TOKEN_HEADER, "")
        if not hmac.compare_digest(sent.encode(), app.state.token.encode()):
            raise ReviewRequestError(
                f"missing or wrong session token (header {TOKEN_HEADER}); open the URL that "
                "`demosift review` printed, which carries it",
                403,
            )
        client = request.headers.get(CLIENT_HEADER, "")
        return client[:64]

    # ------------------------------------------------------------------ page
    @app.get("/", include_in_schema=False)
    def index() -> FileResponse:
        return FileResponse(STATIC_DIR / "index.html", headers={"Cache-Control": "no-cache"})

    @app.get("/favicon.ico", include_in_schema=False)
    def favicon() -> Response:
        return Response(status_code=204)

    app.mount("/static", StaticFiles(directory=STATIC_DIR), name="static")

    # ------------------------------------------------------------------ reads
    @app.get("/api/session")
    def get_session() -> dict[str, Any]:
        return session.summary()

    @app.get("/api/flagged")
    def get_flagged(offset: int = Query(0), limit: int = Query(500)) -> dict[str, Any]:
        return session.flagged_page(offset, limit)

    @app.get("/api/queue")
    def get_queue(offset: int = Query(0), limit: int = Query(500)) -> dict[str, Any]:
        return session.queue_page(offset, limit)

    @app.get("/api/items/{index}")
    def get_item(index: int) -> dict[str, Any]:
        return session.item(index)

    @app.get("/api/corrections")
    def get_corrections() -> dict[str, Any]:
        return session.corrections_snapshot()

    @app.get("/api/changes")
    def get_changes(since: int = Query(0)) -> dict[str, Any]:
        return session.changes(since)

    @app.get("/api/frames/{row}")
    def get_frame(row: int) -> dict[str, Any]:
        return session.frame(row)

    @app.get("/api/frames/{row}/image.png")
    def get_image(row: int) -> Response:
        return Response(
            session.image_png(row), media_type="image/png", headers={"Cache-Control": IMAGE_CACHE}
        )

    @app.get("/api/episodes/{episode}")
    def get_episode(episode: int) -> dict[str, Any]:
        return session.episode(episode)

    @app.get("/api/episodes/{episode}/path.png")
    def get_path(episode: int, mark: int | None = None, size: int = 320) -> Response:
        return Response(
            session.path_png(episode, mark, size),
            media_type="image/png",
            headers={"Cache-Control": IMAGE_CACHE},
        )

    # ------------------------------------------------------------------ writes
    @app.post("/api/corrections")
    async def post_correction(request: Request, client: str = Depends(require_token)) -> Any:
        doc = await _json_object(
            request, 'a JSON object like {"episode": 0, "frame": 0, "decision": "keep"}'
        )
        try:
            body = CorrectionBody.model_validate(doc)
        except ValidationError as exc:
            raise ReviewRequestError(
                f"invalid correction: {_describe_validation(list(exc.errors()))}", 422
            ) from None
        return await run_in_threadpool(
            session.save,
            body.episode,
            body.frame,
            body.decision,
            body.action,
            client=client,
            request=body.request,
        )

    @app.post(BATCH_PATH)
    async def post_batch(request: Request, client: str = Depends(require_token)) -> Any:
        doc = await _json_object(
            request, 'a JSON object like {"items": [{"episode": 0, "frame": 0, "decision": ...}]}'
        )
        try:
            body = BatchBody.model_validate(doc)
        except ValidationError as exc:
            raise ReviewRequestError(
                f"invalid batch: {_describe_validation(list(exc.errors()))}", 422
            ) from None
        items = [item.model_dump() for item in body.items]
        return await run_in_threadpool(session.save_many, items, client=client)

    @app.delete("/api/corrections/{episode}/{frame}")
    def delete_correction(
        episode: int,
        frame: int,
        request: str | None = Query(None, min_length=1, max_length=64),
        client: str = Depends(require_token),
    ) -> dict[str, Any]:
        return session.forget(episode, frame, client=client, request=request)

    return app


async def _json_object(request: Request, expected: str) -> dict[str, Any]:
    """The request's JSON body, refused (4xx) unless it is a JSON object without NaN/Infinity."""
    if request.headers.get("content-type", "").split(";")[0].strip() != "application/json":
        raise ReviewRequestError(
            "send the correction as JSON (Content-Type: application/json)", 415
        )
    raw = await request.body()
    try:
        doc = json.loads(raw, parse_constant=_reject_constant)
    except (ValueError, UnicodeDecodeError) as exc:
        raise ReviewRequestError(f"request body is not valid JSON ({exc})", 400) from None
    if not isinstance(doc, dict):
        raise ReviewRequestError(f"request body must be {expected}", 400)
    return doc


def session_url(host: str, port: int, token: str) -> str:
    """The URL to open: ``http://host:port/?token=...`` (IPv6 hosts in brackets)."""
    shown = f"[{host}]" if ":" in host and not host.startswith("[") else host
    return f"http://{shown}:{port}/?token={token}"


def bind_socket(host: str, port: int) -> socket.socket:
    """Bind a listening TCP socket (port 0 picks a free one) before the server starts."""
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    sock = socket.socket(family, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        sock.bind((host.strip("[]"), port))
    except OSError as exc:
        sock.close()
        raise ConfigError(
            f"cannot listen on {host}:{port} ({exc.strerror or exc}); choose another --port, "
            "or --port 0 for a free one"
        ) from None
    sock.listen(128)
    sock.set_inheritable(True)
    return sock


def serve(
    session: ReviewSession,
    *,
    host: str = "127.0.0.1",
    port: int = 8765,
    token: str | None = None,
    on_ready: Callable[[str], None] | None = None,
) -> None:
    """Serve ``session`` with uvicorn until interrupted (Ctrl-C), then close the store.

    ``on_ready(url)`` is called once the socket listens, with the URL carrying the token.
    """
    import uvicorn

    loopback = host.strip("[]") in ("127.0.0.1", "localhost", "::1")
    allowed = list(LOOPBACK_HOSTS) if loopback else ["*"]
    app = create_app(session, token=token, allowed_hosts=allowed)
    try:
        sock = bind_socket(host, port)
    except BaseException:
        session.close()
        raise
    url = session_url(host, sock.getsockname()[1], app.state.token)
    config = uvicorn.Config(app, log_level="warning", access_log=False, timeout_graceful_shutdown=3)
    server = uvicorn.Server(config)
    try:
        if on_ready is not None:
            on_ready(url)
        server.run(sockets=[sock])
    finally:
        sock.close()
        session.close()
