"""The studio's HTTP API and page (starlette). Every route is JSON except the page, static files and the video.

Every /api/ and /video/ request carries the start's token (rtkdr.studio.guard: Host, Origin, token, body size);
every malformed request is answered 4xx with {"error": text}, never 500.

    GET  /                         the page (static/studio.html)
    GET  /static/<file>            the page's JS/CSS (package data); /static/plotly.min.js from the plotly package
    GET  /api/drives               loaded drives
    GET  /api/params               every parameter by section (value, default, unit, range, doc) + the studio's edits
    POST /api/params/check         {"edits": {key: text}} -> the overrides and the diff against the defaults, or 400 naming the key
    POST /api/preset/load          {"toml": text} -> edits (400: bad TOML / key / value)
    POST /api/preset               {"edits": ...} -> the parameter TOML (keys that differ from the defaults)
    POST /api/run                  {"drive": i, "edits": ...} -> a job (runs in the background); 409 while the drive has one
    POST /api/run_all              {"edits": ...} -> a job: every drive through the sweep executor; 409 while any run is
    GET  /api/jobs/<id>            status, progress [0..1], message, error
    POST /api/cancel               {"drive": i | null} -> the cancelled job running that drive (null: run all), 404: none
    GET  /api/runs/<i>             the drive's run history (each run's overrides, diff, time, metrics), current, baseline,
                                   the difference plot (|lateral| of current minus baseline)
    POST /api/baseline             {"drive": i, "run_id": n | null} -> pin run n as the drive's baseline (null: unpin)
    GET  /api/view/<i>             plan + lateral figures, cursor data, metrics table, rejected fixes, video
    GET  /api/internals/<i>        the internal-variables figure (large: fetched when its panel is open)
    GET  /api/epoch/<i>?t_s=T      interval-DR replay of the fix nearest to T (drive clock, s) in the current run
    GET  /api/run_all              the drives x metrics table, old vs new
    GET  /video/<i>                the drive's video (HTTP range requests: seeking works)
"""

from __future__ import annotations

import contextlib
import json
import math
from pathlib import Path
from typing import Any

from starlette.applications import Starlette
from starlette.concurrency import run_in_threadpool
from starlette.middleware import Middleware
from starlette.requests import Request
from starlette.responses import FileResponse, JSONResponse, Response
from starlette.routing import Route

from rtkdr.core.config import ConfigError
from rtkdr.studio import params_api
from rtkdr.studio.compare import lateral_difference, name_pinned_baseline, param_diff
from rtkdr.studio.epochs_api import epochs_routes
from rtkdr.studio.figures import (
    METRIC_ROWS,
    clean,
    internals_figure,
    metrics_table,
    view_payload,
)
from rtkdr.studio.guard import MAX_BODY_BYTES, TOKEN_QUERY, Guard, new_token
from rtkdr.studio.state import RunRefused, Studio
from rtkdr.studio.video import inside_folder

STATIC = Path(__file__).parent / "static"
STATIC_FILES = {"studio.js": "text/javascript", "studio.css": "text/css", "studio.html": "text/html"}
STATIC_FILES |= {"epochs.js": "text/javascript", "plots.js": "text/javascript"}  # helper D: the epoch debugger, the fast cursor
STATIC_FILES |= {"runs.js": "text/javascript"}  # the run history, baseline, difference plot, URL parameters, run-all table


def plotly_js_path() -> Path:
    """plotly.min.js as the installed plotly package ships it (the page works offline)."""
    import plotly

    path = Path(plotly.__file__).parent / "package_data" / "plotly.min.js"
    if not path.is_file():
        raise FileNotFoundError(f"{path}: plotly.min.js not found in the installed plotly package")
    return path


class NoSuchDrive(LookupError):
    """A request names a drive slot the studio does not have (answered 404)."""


class BadRequest(ValueError):
    """A malformed request (answered 400 with its text)."""


MAX_INDEX_DIGITS = 9  # a drive, run or job number; longer is malformed (int() of 5000 digits raises, or takes long)


def index_of(value: Any, what: str) -> int:
    """A drive / run / job number from JSON or a path: a non-negative integer, not a bool, a float, null or text."""
    if isinstance(value, str) and value.isdigit() and len(value) <= MAX_INDEX_DIGITS:
        return int(value)
    if isinstance(value, int) and not isinstance(value, bool) and 0 <= value < 10 ** MAX_INDEX_DIGITS:
        return value
    shown = repr(value) if not isinstance(value, (str, int)) or len(str(value)) <= 40 else f"a number of {len(str(value))} digits"
    raise BadRequest(f"{what} must be a whole number 0, 1, ...; got {shown}")


def _no_constant(name: str) -> float:
    raise ValueError(f"{name} is not a JSON number (JSON has no Infinity or NaN)")


def _finite_float(text: str) -> float:
    v = float(text)
    if not math.isfinite(v):
        raise ValueError(f"{text[:20]}... is beyond the range of a float")
    return v


def parse_json(raw: bytes) -> dict[str, Any]:
    """A request body as a JSON object; anything else (not JSON, Infinity, 5000-digit numbers, nesting past the stack)
    raises ConfigError with the reason. Runs in a worker thread: a large body does not stall the event loop."""
    try:
        data = json.loads(raw or b"{}", parse_constant=_no_constant, parse_float=_finite_float)
    except (ValueError, RecursionError, UnicodeDecodeError) as exc:  # JSONDecodeError is a ValueError
        raise ConfigError(f"request body is not JSON the studio takes: {type(exc).__name__}: {str(exc)[:160]}") from None
    if not isinstance(data, dict):
        raise ConfigError(f"request body must be a JSON object {{...}}, not {type(data).__name__}")
    return data


def _error(message: str, status: int = 400) -> JSONResponse:
    return JSONResponse({"error": message}, status_code=status)


def _json(obj: Any) -> JSONResponse:
    return JSONResponse(clean(obj))


async def _body(request: Request) -> dict[str, Any]:
    # JSON only: a cross-site page cannot send that without a CORS preflight, which this server never grants
    if not request.headers.get("content-type", "").startswith("application/json"):
        raise ConfigError("send the request body as JSON (content-type: application/json)")
    return await run_in_threadpool(parse_json, await request.body())


def _edit_text(key: str, value: Any) -> str:
    if isinstance(value, str):
        return value
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(value)
    raise ConfigError(f"edits: '{key[:80]}' must be the value's text (a string, number or true/false), not {type(value).__name__}")


def _edits(data: dict[str, Any]) -> dict[str, Any]:
    edits = data.get("edits")
    if edits is None:
        edits = {}
    if not isinstance(edits, dict):
        raise ConfigError(f"'edits' must be an object {{key: value text}}, not {type(edits).__name__}")
    return params_api.parse_edits({k: _edit_text(k, v) for k, v in edits.items()})


async def _edits_of(request: Request) -> tuple[dict[str, Any], dict[str, Any]]:
    """The body and its checked edits (parsed and checked in a worker thread)."""
    data = await _body(request)
    return data, await run_in_threadpool(_edits, data)


def create_app(studio: Studio, allowed_hosts: list[str] | None = None, token: str | None = None,
               max_body_bytes: int = MAX_BODY_BYTES) -> Starlette:
    """The ASGI app over a loaded :class:`Studio`.

    allowed_hosts: the Host names served (others get 400: a DNS-rebinding page cannot reach the API); None: any.
    token: the token every /api/ and /video/ request must carry (None: a new random one, ``app.state.token``).
    """
    token = token or new_token()

    async def page(request: Request) -> Response:
        return FileResponse(STATIC / "studio.html", media_type="text/html")

    async def static(request: Request) -> Response:
        name = request.path_params["name"]
        if name == "plotly.min.js":
            return FileResponse(plotly_js_path(), media_type="text/javascript")
        if name not in STATIC_FILES:
            return _error(f"no static file {name!r}", 404)
        return FileResponse(STATIC / name, media_type=STATIC_FILES[name])

    async def drives(request: Request) -> Response:
        return _json([{"id": s.slot_id, "name": s.drive.name, "folder": str(s.path), "video": s.video is not None,
                       "runs": len(s.history)} for s in studio.slots])

    async def params(request: Request) -> Response:
        from rtkdr.core import Params

        return _json({"sections": params_api.params_listing(Params())})

    async def check(request: Request) -> Response:
        try:
            _, overrides = await _edits_of(request)
        except ConfigError as exc:
            return _error(str(exc))
        from rtkdr.core import Params

        return _json({"overrides": {k: params_api.toml_text(v) for k, v in overrides.items()},
                      "diff": params_api.diff_from_defaults(Params().with_overrides(overrides))})

    async def preset_load(request: Request) -> Response:
        try:
            data = await _body(request)
            text, name = data.get("toml", ""), data.get("name") or "preset"
            if not isinstance(text, str) or not isinstance(name, str):
                raise ConfigError("'toml' must be the file's text and 'name' its name (strings)")
            overrides = await run_in_threadpool(params_api.overrides_from_toml, text, name[:200])
        except ConfigError as exc:
            return _error(str(exc))
        return _json({"edits": {k: params_api.toml_text(v) for k, v in overrides.items()}})

    async def preset_save(request: Request) -> Response:
        from rtkdr.core import Params

        try:
            _, overrides = await _edits_of(request)
        except ConfigError as exc:
            return _error(str(exc))
        return Response(params_api.preset_toml(Params().with_overrides(overrides)), media_type="application/toml",
                        headers={"content-disposition": 'attachment; filename="rtkdr-params.toml"'})

    def _slot(request: Request, key: str = "drive"):
        """The drive slot the path names; an unknown one answers 404 (the app's NoSuchDrive handler, for every route)."""
        return _drive_slot(index_of(request.path_params.get(key), "the drive in the path"))

    def _drive_slot(i: int):
        try:
            return studio.slot(i)
        except KeyError as exc:
            raise NoSuchDrive(exc.args[0]) from None

    def _body_slot(data: dict[str, Any]):
        return _drive_slot(index_of(data.get("drive", 0), "'drive'"))

    async def run(request: Request) -> Response:
        try:
            data, overrides = await _edits_of(request)
            slot = _body_slot(data)
            job = await run_in_threadpool(studio.submit_run, slot, overrides)
        except ConfigError as exc:
            return _error(str(exc))
        except RunRefused as exc:
            return _error(str(exc), 409)
        return _json(job.to_json())

    async def run_all(request: Request) -> Response:
        try:
            _, overrides = await _edits_of(request)
            job = await run_in_threadpool(studio.submit_run_all, overrides)
        except ConfigError as exc:
            return _error(str(exc))
        except RunRefused as exc:
            return _error(str(exc), 409)
        return _json(job.to_json())

    async def cancel(request: Request) -> Response:
        try:
            data = await _body(request)
        except ConfigError as exc:
            return _error(str(exc))
        slot = None if data.get("drive", 0) is None else _body_slot(data)
        job = studio.cancel(slot)
        if job is None:
            return _error(f"nothing to cancel: {'no run all' if slot is None else slot.drive.name + ' has no run'} queued or running", 404)
        return _json(job.to_json())

    def runs(request: Request) -> Response:  # sync: the difference series takes a few ms per run pair
        slot = _slot(request)
        cur, base = slot.current, slot.baseline
        history = []
        for h in reversed(slot.history):
            against = base if base is not None and h["run_id"] != base.run_id else None
            history.append(h | {"diff_vs_baseline": param_diff(h["overrides"], {k: params_api.toml_text(v) for k, v in against.overrides.items()})
                                if against is not None else []})
        return _json({"drive": slot.slot_id, "current_run_id": cur.run_id if cur is not None else None,
                      "baseline_run_id": base.run_id if base is not None else None, "pinned_run_id": slot.pinned_id,
                      "history": history, "difference": lateral_difference(slot.drive, cur, base) if cur is not None and base is not None else None})

    async def baseline(request: Request) -> Response:
        try:
            data = await _body(request)
            slot = _body_slot(data)
            run_id = data.get("run_id")
            slot.pin(None if run_id is None else index_of(run_id, "'run_id'"))
        except ConfigError as exc:
            return _error(str(exc))
        except KeyError as exc:
            return _error(exc.args[0], 404)
        return _json({"drive": slot.slot_id, "pinned_run_id": slot.pinned_id,
                      "baseline_run_id": slot.baseline.run_id if slot.baseline is not None else None})

    async def run_all_table(request: Request) -> Response:
        return _json({"rows": studio.run_all_rows, "labels": {m: label for m, label, _ in METRIC_ROWS},
                      "better": {m: better for m, _, better in METRIC_ROWS}})

    async def job(request: Request) -> Response:
        job_id = index_of(request.path_params["job_id"], "the job in the path")
        j = studio.queue.get(job_id)
        if j is None:
            return _error(f"no job {job_id}", 404)
        return _json(j.to_json())

    def view(request: Request) -> Response:  # sync: starlette runs it in a thread (figure building takes ~0.3 s)
        slot = _slot(request)
        cur, prev = slot.current, slot.baseline
        payload = view_payload(slot.drive, cur, prev, lane_map=slot.lane_map)
        payload = name_pinned_baseline(payload, slot)  # not the run before: say which it is
        payload["metrics"] = metrics_table(cur, prev)
        payload["drive"] = {"id": slot.slot_id, "name": slot.drive.name, "description": str(slot.drive.config.get("description", ""))}
        payload["runs"] = {name: ({"run_id": r.run_id, "overrides": {k: params_api.toml_text(v) for k, v in r.overrides.items()},
                                   "wall_s": round(r.wall_s, 3), "notes": r.result.notes, "source": slot.sources.get(r.run_id, "run"),
                                   "rejections": r.result.engine_rejections} if r is not None else None)
                           for name, r in (("current", cur), ("baseline", prev))}
        payload["runs"]["pinned_run_id"] = slot.pinned_id
        rejected = []
        if cur is not None:
            rep = slot.replayer(cur)
            for i in rep.rejected():
                _, _, reason = rep.engine_decision(i)
                rejected.append({"index": i, "t_s": float(cur.fixes.t_s[i]), "reason": reason})
        payload["rejected"] = rejected
        v = slot.video
        # the video element cannot send the token header: its URL carries it (the answer goes to token holders only)
        payload["video"] = {"url": f"/video/{slot.slot_id}?{TOKEN_QUERY}={token}", "start_t_s": v.start_t_s, "offset_s": v.offset_s,
                            "file": v.path.name} if v is not None else None
        return _json(payload)

    def internals(request: Request) -> Response:
        slot = _slot(request)
        base = slot.baseline
        figure = name_pinned_baseline(internals_figure(slot.drive, slot.current, base), slot)
        return _json({"figure": figure, "run_id": slot.current.run_id if slot.current is not None else 0})

    def epoch(request: Request) -> Response:
        slot = _slot(request)
        if slot.current is None:
            return _error(f"{slot.drive.name} has not been run yet", 409)
        try:
            t_s = float(request.query_params["t_s"])
            if not math.isfinite(t_s):
                raise ValueError(t_s)
        except (KeyError, ValueError):
            return _error("give the epoch's time: /api/epoch/<drive>?t_s=<drive clock, s> (a finite number)")
        rep = slot.replayer(slot.current)
        try:
            r = rep.replay(rep.nearest(t_s))
        except ValueError as exc:
            return _error(str(exc), 409)
        from dataclasses import asdict

        return _json(asdict(r) | {"run_id": slot.current.run_id})

    async def video(request: Request) -> Response:
        slot = _slot(request)
        if slot.video is None:
            return _error(f"{slot.drive.name} has no video (docs/drive_format.md, Video)", 404)
        # checked again at every request: the file may have been replaced by a symlink since the start
        if not inside_folder(slot.video.path, slot.path):
            return _error(f"{slot.video.path.name}: not a file inside the drive folder {slot.path} (any more): not served", 403)
        return FileResponse(slot.video.path, media_type=slot.video.media_type)

    routes = [
        Route("/", page),
        Route("/favicon.ico", lambda request: Response(status_code=204)),
        Route("/static/{name}", static),
        Route("/api/drives", drives),
        Route("/api/params", params),
        Route("/api/params/check", check, methods=["POST"]),
        Route("/api/preset/load", preset_load, methods=["POST"]),
        Route("/api/preset", preset_save, methods=["POST"]),
        Route("/api/run", run, methods=["POST"]),
        Route("/api/run_all", run_all, methods=["POST"]),
        Route("/api/run_all", run_all_table, methods=["GET"]),
        Route("/api/cancel", cancel, methods=["POST"]),
        Route("/api/baseline", baseline, methods=["POST"]),
        # numbers in paths are checked by index_of (starlette's int convertor answers 5000 digits with a 500)
        Route("/api/jobs/{job_id}", job),
        Route("/api/runs/{drive}", runs),
        Route("/api/view/{drive}", view),
        Route("/api/epoch/{drive}", epoch),
        *epochs_routes(studio),  # helper D: /api/fixes (studio/epochs_api.py)
        Route("/api/internals/{drive}", internals),
        Route("/video/{drive}", video),
    ]
    @contextlib.asynccontextmanager
    async def lifespan(app):
        yield
        studio.queue.shutdown()

    middleware = [Middleware(Guard, token=token, allowed_hosts=allowed_hosts, max_body_bytes=max_body_bytes)]
    app = Starlette(routes=routes, lifespan=lifespan, middleware=middleware,
                    exception_handlers={NoSuchDrive: lambda request, exc: _error(str(exc), 404),
                                        BadRequest: lambda request, exc: _error(str(exc), 400),
                                        # starlette's own answers (no such route, wrong method) as JSON with a message too
                                        404: lambda request, exc: _error(f"no route {request.url.path[:200]!r} (app.py lists them)", 404),
                                        405: lambda request, exc: _error(f"{request.method} is not served at {request.url.path[:200]!r}", 405)})
    app.state.studio = studio
    app.state.token = token
    return app

