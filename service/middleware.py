"""Request plumbing: request ids, one log line per request, and JSON for every unexpected error.

A pure ASGI middleware (not ``BaseHTTPMiddleware``) so that it sees every response, including
the 500 that Starlette's error middleware sends for an exception nothing else handled, and
adds ``X-Request-ID`` to all of them. It also holds the body-size limit on the stream, whether
or not the client sends ``Content-Length`` (Starlette's own limiter answers plain text, not the
API's JSON error shape).
"""

from __future__ import annotations

import json
import logging
import math
import re
import time
import traceback
import uuid
from collections.abc import Callable, Coroutine, Mapping, Sequence
from typing import Any

import numpy as np
from fastapi.exceptions import RequestValidationError
from fastapi.routing import APIRoute
from starlette.datastructures import MutableHeaders
from starlette.exceptions import HTTPException
from starlette.requests import Request
from starlette.responses import JSONResponse, Response
from starlette.types import ASGIApp, Message, Receive, Scope, Send

log = logging.getLogger("dropperlife.http")
Observe = Callable[[str, str, int, float], None]
"""(method, route template, status, seconds) of a finished request."""

REQUEST_ID_HEADER = "X-Request-ID"
PROBES = frozenset({"/health", "/ready", "/metrics"})
_CLIENT_ID = re.compile(r"[A-Za-z0-9._:-]{1,128}")


def json_line(**fields: object) -> str:
    """One structured log line."""
    return json.dumps(fields, separators=(",", ":"), default=str)


def request_id_of(scope: Scope) -> str:
    """The request's id: set by :class:`RequestContext` (``-`` outside a request)."""
    return str(scope.get("state", {}).get("request_id", "-"))


def error_body(loc: list[str | int], msg: str, kind: str) -> dict[str, Any]:
    """The one error shape of the API (FastAPI's 422 list)."""
    return {"detail": [{"loc": loc, "msg": msg, "type": kind}]}


class ErrorResponse(JSONResponse):
    """An error's JSON in ASCII: what it echoes of the request (a key, a value) may hold a lone
    UTF-16 surrogate, which UTF-8 cannot encode; escaped, it is still the JSON the client sent."""

    def render(self, content: Any) -> bytes:
        return json.dumps(content, ensure_ascii=True, allow_nan=False, separators=(",", ":")).encode("ascii")


BRANCH_LABEL = re.compile(
    r"literal\[.*\]"  # literal['rigid']
    r"|[a-z]+(?:-[a-z]+)+(?:\[.*\])?"  # constrained-float, function-after[...], json-or-python[...]
    r"|[a-z]+\[.*\]"  # list[float], tuple[...]
    r"|[A-Z][A-Za-z0-9]*"  # a model's class name: CustomCurveSpec
    r"|float|int|str|bool|none",
    re.DOTALL,
)
MODEL_KIND = frozenset({"model_type", "model_attributes_type", "dict_type"})


def is_branch_label(segment: str | int) -> bool:
    """pydantic names the branch of a union in an error's loc ("literal['rigid']",
    "constrained-float", "CustomCurveSpec"); request fields are snake_case names, indices or
    dropper ids ("5-1")."""
    return isinstance(segment, str) and BRANCH_LABEL.fullmatch(segment) is not None


MAX_ERRORS_LISTED = 100
"""The most errors a 422 lists; past them one more item says how many there were in all (an array
of a million bad values was a million items: 140 MB of answer and 38 s of the server's time)."""
MAX_ERRORS_READ = 10_000
"""The most of pydantic's errors read to find those listed (a union's branch errors are next to
each other among the first ones; what lies beyond is counted, not read)."""


def validation_details(errors: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """pydantic's errors as the API's ``[{loc, msg, type}]``: locs are field paths (union branch
    labels dropped), and of a union's branches only those that fit the value sent speak: a number
    or an object where a preset name may also go is told what is wrong with it, not that it is
    not a preset name; a name is not told it is not an object. At most
    :data:`MAX_ERRORS_LISTED`, then one item (``loc`` ``["body"]``, type ``too_many_errors``)
    with the count."""
    items: list[dict[str, Any]] = [
        {
            "loc": [seg for seg in e.get("loc", ()) if not is_branch_label(seg)],
            "msg": str(e.get("msg", "")).removeprefix("Value error, "),  # pydantic's prefix of a validator's reason
            "type": str(e.get("type", "")),
            "text": isinstance(e.get("input"), str),
            "branch": any(is_branch_label(seg) for seg in e.get("loc", ())),
        }
        for e in errors[:MAX_ERRORS_READ]
    ]

    branches = [item for item in items if item["branch"]]  # few: a union's errors, not an array's

    def superseded(item: dict[str, Any]) -> bool:
        if not item["branch"]:
            return False
        n = len(item["loc"])
        others = [o for o in branches if o is not item and o["loc"][:n] == item["loc"]]
        if item["type"] == "literal_error":  # another branch took the kind of value and found it wrong
            return not item["text"] and any(o["type"] not in MODEL_KIND for o in others)
        if item["type"] in MODEL_KIND:  # a name sent where a preset name or an object may go
            return item["text"] and any(o["type"] == "literal_error" for o in others)
        return False

    out: list[dict[str, Any]] = []
    seen: set[tuple[tuple[str | int, ...], str, str]] = set()  # a set: 1e5 errors of an array stay linear
    for item in items:
        key = (tuple(item["loc"]), item["msg"], item["type"])
        if key not in seen and not superseded(item):
            seen.add(key)
            out.append({"loc": item["loc"], "msg": item["msg"], "type": item["type"]})
    if len(out) > MAX_ERRORS_LISTED or len(errors) > MAX_ERRORS_READ:
        shown = out[:MAX_ERRORS_LISTED]
        more = f"{len(errors)} errors in all" if len(errors) > MAX_ERRORS_READ else f"{len(out)} in all"
        out = [
            *shown,
            {
                "loc": ["body"],
                "msg": f"and more: the first {len(shown)} are listed, {more} (mend these and send again)",
                "type": "too_many_errors",
            },
        ]
    return out


class BodyTooLarge(HTTPException):
    """The request body passed the size limit (raised while it is read)."""

    def __init__(self, limit_bytes: int) -> None:
        super().__init__(413, detail=body_too_large_message(limit_bytes))


def body_too_large_message(limit_bytes: int) -> str:
    return f"request body larger than the limit of {limit_bytes} bytes (setting DROPPERLIFE_MAX_REQUEST_BYTES)"


class RequestContext:
    """Give every request an id (the client's ``X-Request-ID`` when it is a plain token, else a
    new one), echo it on the response, hold the body to ``max_body_bytes`` and log one JSON line
    per request."""

    def __init__(self, app: ASGIApp, max_body_bytes: int, observe: Observe | None = None) -> None:
        self.app = app
        self.max_body_bytes = max_body_bytes
        self.observe = observe

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        given = Request(scope).headers.get(REQUEST_ID_HEADER, "")
        request_id = given if _CLIENT_ID.fullmatch(given) else uuid.uuid4().hex
        scope.setdefault("state", {})["request_id"] = request_id
        t0 = time.perf_counter()
        status = 500

        async def send_with_id(message: Message) -> None:
            nonlocal status
            if message["type"] == "http.response.start":
                status = int(message["status"])
                headers = MutableHeaders(scope=message)
                headers[REQUEST_ID_HEADER] = request_id
                headers.setdefault("X-Content-Type-Options", "nosniff")  # a JSON or CSV is never sniffed as HTML
                headers.add_vary_header("X-API-Key")  # what a key may read differs: no shared cache mixes them
            await send(message)

        limit = self.max_body_bytes
        received = 0

        async def receive_within_limit() -> Message:
            nonlocal received
            message = await receive()
            if message["type"] == "http.request":
                received += len(message.get("body", b""))
                if received > limit:
                    raise BodyTooLarge(limit)
            return message

        length = Request(scope).headers.get("content-length")
        head = scope["method"] == "HEAD"
        inner_scope = {**scope, "method": "GET"} if head else scope  # HEAD: the GET, without its body

        async def send_head(message: Message) -> None:
            """The GET's status and headers (its Content-Length included, RFC 9110 9.3.2), no body."""
            if message["type"] == "http.response.body":
                if message.get("more_body", False):
                    return
                message = {"type": "http.response.body", "body": b"", "more_body": False}
            await send_with_id(message)

        try:
            if length is not None and not length.isdigit():
                response: Response = ErrorResponse(
                    status_code=400,
                    content=error_body(
                        ["header", "content-length"], f"must be a number of bytes, got {length!r}", "invalid_header"
                    ),
                )
                await response(scope, receive, send_head if head else send_with_id)
            elif length is not None and int(length) > limit:
                response = ErrorResponse(
                    status_code=413, content=error_body(["body"], body_too_large_message(limit), "limit_exceeded")
                )
                await response(scope, receive, send_head if head else send_with_id)
            else:
                await self.app(inner_scope, receive_within_limit, send_head if head else send_with_id)
        finally:
            seconds = time.perf_counter() - t0
            route = getattr(inner_scope.get("route"), "path", None) or "unmatched"  # set by the router
            if self.observe is not None:
                self.observe(str(scope.get("method")), route, status, seconds)
            log.log(
                logging.DEBUG if route in PROBES else logging.INFO,  # probes every few seconds: debug
                json_line(
                    event="request",
                    request_id=request_id,
                    method=scope.get("method"),
                    path=scope.get("path"),
                    route=route,
                    status=status,
                    ms=round(1000 * seconds, 1),
                ),
            )


async def internal_error(request: Request, exc: Exception) -> JSONResponse:
    """Any exception nothing else handled: a logged traceback and a JSON 500 naming the request id."""
    request_id = request_id_of(request.scope)
    log.error(
        json_line(
            event="internal_error",
            request_id=request_id,
            method=request.method,
            path=request.url.path,
            error=f"{type(exc).__name__}: {exc}",
            traceback=traceback.format_exception(exc, limit=8),
        )
    )
    return ErrorResponse(
        status_code=500,
        content=error_body(
            [], f"internal error; the server log has it under request id {request_id}", "internal_error"
        ),
        headers={REQUEST_ID_HEADER: request_id},
    )


def _no_duplicate_keys(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    """``json.loads`` hook: a key given twice in one object is an error, not the last one winning."""
    out: dict[str, Any] = {}
    for key, value in pairs:
        if key in out:
            raise DuplicateKey(key)
        out[key] = value
    return out


class _Repeated(dict[str, Any]):
    """An object of the body that repeats ``key`` (:func:`_mark_duplicates`)."""

    key: str


def _mark_duplicates(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    """``json.loads`` hook: objects as dicts, the first one repeating a key marked with it."""
    out: dict[str, Any] = {}
    repeated = None
    for key, value in pairs:
        if key in out and repeated is None:
            repeated = key
        out[key] = value
    if repeated is None:
        return out
    marked = _Repeated(out)
    marked.key = repeated
    return marked


def duplicate_key_loc(body: bytes) -> tuple[str | int, ...]:
    """Where in a body (known to repeat a key) the first object in document order that repeats
    one is, and the key: the ``loc`` after "body" (e.g. ("train", "speed_kmh"))."""
    stack: list[tuple[tuple[str | int, ...], Any]] = [((), json.loads(body, object_pairs_hook=_mark_duplicates))]
    while stack:
        path, node = stack.pop()
        if isinstance(node, _Repeated):
            return (*path, node.key)
        children = (
            list(node.items()) if isinstance(node, dict) else list(enumerate(node)) if isinstance(node, list) else []
        )
        stack.extend(((*path, k), v) for k, v in reversed(children))
    raise AssertionError("no object of the body repeats a key")


class DuplicateKey(ValueError):
    def __init__(self, key: str) -> None:
        super().__init__(key)
        self.key = key


def _is_json(content_type: str) -> bool:
    media = content_type.split(";", 1)[0].strip().lower()
    return media == "application/json" or (media.startswith("application/") and media.endswith("+json"))


class JsonRoute(APIRoute):
    """A route whose JSON body must say so (else 415) and must not repeat a key (else 422); with
    API keys, its key is checked (401 / 403) before the body is read.

    The body is read (within the app's size limit) and parsed here once; FastAPI then uses the
    parsed value Starlette caches on the request.
    """

    def get_route_handler(self) -> Callable[[Request], Coroutine[Any, Any, Response]]:
        handler = super().get_route_handler()
        if self.body_field is None:
            return handler

        async def strict_json(request: Request) -> Response:
            settings = getattr(request.app.state, "settings", None)
            if settings is not None and (settings.api_keys or settings.admin_keys):
                from .security import identify

                # every route with a body submits or computes work: its key is checked before the
                # body is read (a caller without one gets 401, not a 422 about a body never used)
                identify(settings, request.headers.get("x-api-key"))
            body = await request.body()
            if body:
                content_type = request.headers.get("content-type", "")
                if not _is_json(content_type):
                    return ErrorResponse(
                        status_code=415,
                        content=error_body(
                            ["header", "content-type"],
                            f"the body must be JSON (content-type application/json), got {content_type or 'none'!r}",
                            "unsupported_media_type",
                        ),
                    )
                try:
                    request._json = json.loads(body, object_pairs_hook=_no_duplicate_keys)
                    json.dumps(request._json, ensure_ascii=False).encode("utf-8")  # no lone surrogate in it
                except UnicodeEncodeError as exc:
                    lone = f"\\u{ord(exc.object[exc.start]):04x}"
                    raise RequestValidationError(
                        [
                            {
                                "loc": ("body",),
                                "msg": f"the JSON body holds a lone UTF-16 surrogate ({lone}), which is no "
                                "character: escapes of characters beyond U+FFFF come in pairs",
                                "type": "json_invalid",
                            }
                        ]
                    ) from None
                except DuplicateKey as exc:
                    try:  # the whole path; a body broken past the repeated key: the key alone
                        loc = duplicate_key_loc(body)
                    except (ValueError, RecursionError):
                        loc = (exc.key,)
                    raise RequestValidationError(
                        [
                            {
                                "loc": ("body", *loc),
                                "msg": f"key {loc[-1]!r} appears twice in one JSON object",
                                "type": "duplicate_key",
                            }
                        ]
                    ) from None
                except json.JSONDecodeError:
                    pass  # FastAPI parses it again and answers its JSON decode error (422)
                except (ValueError, RecursionError) as exc:  # not UTF-8, an integer too long, nested too deep
                    reason = (
                        "is nested too deeply"
                        if isinstance(exc, RecursionError)
                        else "is not UTF-8 text"
                        if isinstance(exc, UnicodeDecodeError)
                        else "holds an integer of more than 4300 digits"
                        if "digits" in str(exc)
                        else "cannot be read as JSON"
                    )
                    raise RequestValidationError(
                        [{"loc": ("body",), "msg": f"the JSON body {reason}", "type": "json_invalid"}]
                    ) from None
                junk = _long_array_junk(getattr(request, "_json", None), ("body",))
                if junk is not None:
                    raise RequestValidationError([junk])
            return await handler(request)

        return strict_json


LONG_ARRAY_ITEMS = 10_000
"""An array longer than this must hold finite numbers only (the API's long arrays are histories
and cycles): it is refused at its first other item, with the count, before pydantic builds an
error object per item in the event loop (a 1M-item array of strings held every other request,
GET /health 8 s; 4M, at the body size limit, about 50 s and GBs). Numbers out of a field's range
are still pydantic's to tell, one error each (1M of them take it about 8 s)."""


def _finite_number(v: Any) -> bool:
    return not isinstance(v, bool) and (isinstance(v, int) or (isinstance(v, float) and math.isfinite(v)))


def _long_array_junk(value: Any, loc: tuple[str | int, ...]) -> dict[str, Any] | None:
    """The first long array or object (over :data:`LONG_ARRAY_ITEMS` items) holding an item that
    is no finite number, as one error with the count."""
    if isinstance(value, dict | list):
        keys = list(value) if isinstance(value, dict) else range(len(value))
        items = list(value.values()) if isinstance(value, dict) else value
        if len(items) > LONG_ARRAY_ITEMS:
            if _all_finite_numbers(items):
                return None
            bad = [i for i, v in enumerate(items) if not _finite_number(v)]
            if not bad:  # integers beyond the float range: pydantic tells them
                return None
            first = items[bad[0]]
            what = f"{first!r}" if isinstance(first, float) else f"a {type(first).__name__}"
            kind = "an object" if isinstance(value, dict) else "an array"
            return {
                "loc": (*loc, keys[bad[0]]),
                "msg": f"{kind} of {len(items)} items must hold finite numbers only; {len(bad)} of its items "
                f"are not (the first: {what})",
                "type": "float_type",
            }
        for key, item in zip(keys, items, strict=True):
            found = _long_array_junk(item, (*loc, key))
            if found is not None:
                return found
    return None


def _all_finite_numbers(items: list[Any]) -> bool:
    """Every item an int or a finite float (not a bool): the types by a set, the values by numpy
    (0.3 s for 5M samples, against 0.6 s item by item)."""
    if not set(map(type, items)) <= {int, float}:
        return False
    try:
        return bool(np.isfinite(np.asarray(items, dtype=float)).all())
    except OverflowError:  # an int beyond the float range
        return False
