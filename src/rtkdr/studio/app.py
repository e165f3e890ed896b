"""The studio's HTTP API and page (starlette). Every route is JSON except the page, static files and the video.

    GET  /                         the page (static/studio.html)
    GET  /static/<file>            the page's JS/CSS (package data); /static/plotly.min.js from the plotly package
    GET  /api/drives               loaded drives
    GET  /api/params               every parameter by section (value, default, unit, range, doc) + the studio's edits
    POST /api/params/check         {"edits": {key: text}} -> the overrides and the diff against the defaults, or 400 naming the key
    POST /api/preset/load          {"toml": text} -> edits (400: bad TOML / key / value)
    POST /api/preset               {"edits": ...} -> the parameter TOML (keys that differ from the defaults)
    POST /api/run                  {"drive": i, "edits": ...} -> a job (runs in the background)
    POST /api/run_all              {"edits": ...} -> a job: every drive through the sweep executor
    GET  /api/jobs/<id>            status, progress [0..1], message, error
    GET  /api/view/<i>             plan + lateral figures, cursor data, metrics table, rejected fixes, video
    GET  /api/internals/<i>        the internal-variables figure (large: fetched when its panel is open)
    GET  /api/epoch/<i>?t_s=T      interval-DR replay of the fix nearest to T (drive clock, s) in the current run
    GET  /api/run_all              the drives x metrics table, old vs new
    GET  /video/<i>                the drive's video (HTTP range requests: seeking works)
"""

from __future__ import annotations

import contextlib
import json
from pathlib import Path
from typing import Any

from starlette.applications import Starlette
from starlette.middleware import Middleware
from starlette.middleware.trustedhost import TrustedHostMiddleware
from starlette.requests import Request
from starlette.responses import FileResponse, JSONResponse, Response
from starlette.routing import Route

from rtkdr.core.config import ConfigError
from rtkdr.studio import params_api
from rtkdr.studio.figures import clean, internals_figure, metrics_table, view_payload
from rtkdr.studio.state import Studio

STATIC = Path(__file__).parent / "static"
STATIC_FILES = {"studio.js": "text/javascript", "studio.css": "text/css", "studio.html": "text/html"}


def plotly_js_path() -> Path:
    """plotly.min.js as the installed plotly package ships it (the page works offline)."""
    import plotly

    path = Path(plotly.__file__).parent / "package_data" / "plotly.min.js"
    if not path.is_file():
        raise FileNotFoundError(f"{path}: plotly.min.js not found in the installed plotly package")
    return path


class NoSuchDrive(LookupError):
    """A request names a drive slot the studio does not have (answered 404)."""


def _error(message: str, status: int = 400) -> JSONResponse:
    return JSONResponse({"error": message}, status_code=status)


def _json(obj: Any) -> JSONResponse:
    return JSONResponse(clean(obj))


async def _body(request: Request) -> dict[str, Any]:
    # JSON only: a cross-site page cannot send that without a CORS preflight, which this server never grants
    if not request.headers.get("content-type", "").startswith("application/json"):
        raise ConfigError("send the request body as JSON (content-type: application/json)")
    try:
        data = json.loads(await request.body() or b"{}")
    except json.JSONDecodeError as exc:
        raise ConfigError(f"request body is not JSON: {exc}") from exc
    if not isinstance(data, dict):
        raise ConfigError("request body must be a JSON object")
    return data


def _edits(data: dict[str, Any]) -> dict[str, Any]:
    edits = data.get("edits") or {}
    if not isinstance(edits, dict):
        raise ConfigError("'edits' must be an object {key: value text}")
    return params_api.parse_edits({str(k): str(v) for k, v in edits.items()})


def create_app(studio: Studio, allowed_hosts: list[str] | None = None) -> Starlette:
    """The ASGI app over a loaded :class:`Studio`.

    allowed_hosts: the Host header values served (others get 400: a DNS-rebinding page cannot reach the API); None: any.
    """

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
                       "runs": int(s.current is not None) + int(s.previous is not None)} for s in studio.slots])

    async def params(request: Request) -> Response:
        from rtkdr.core import Params

        return _json({"sections": params_api.params_listing(Params())})

    async def check(request: Request) -> Response:
        try:
            overrides = _edits(await _body(request))
        except ConfigError as exc:
            return _error(str(exc))
        from rtkdr.core import Params

        return _json({"overrides": {k: params_api.toml_text(v) for k, v in overrides.items()},
                      "diff": params_api.diff_from_defaults(Params().with_overrides(overrides))})

    async def preset_load(request: Request) -> Response:
        try:
            data = await _body(request)
            overrides = params_api.overrides_from_toml(str(data.get("toml", "")), source=str(data.get("name") or "preset"))
        except ConfigError as exc:
            return _error(str(exc))
        return _json({"edits": {k: params_api.toml_text(v) for k, v in overrides.items()}})

    async def preset_save(request: Request) -> Response:
        from rtkdr.core import Params

        try:
            overrides = _edits(await _body(request))
        except ConfigError as exc:
            return _error(str(exc))
        return Response(params_api.preset_toml(Params().with_overrides(overrides)), media_type="application/toml",
                        headers={"content-disposition": 'attachment; filename="rtkdr-params.toml"'})

    def _slot(request: Request, key: str = "drive"):
        """The drive slot the path names; an unknown one answers 404 (the app's NoSuchDrive handler, for every route)."""
        try:
            return studio.slot(int(request.path_params.get(key, -1)))
        except (KeyError, ValueError) as exc:
            raise NoSuchDrive(str(exc)) from None

    async def run(request: Request) -> Response:
        try:
            data = await _body(request)
            overrides = _edits(data)
            slot = studio.slot(int(data.get("drive", 0)))
        except ConfigError as exc:
            return _error(str(exc))
        except (KeyError, ValueError) as exc:
            return _error(str(exc), 404)
        return _json(studio.submit_run(slot, overrides).to_json())

    async def run_all(request: Request) -> Response:
        try:
            overrides = _edits(await _body(request))
        except ConfigError as exc:
            return _error(str(exc))
        return _json(studio.submit_run_all(overrides).to_json())

    async def run_all_table(request: Request) -> Response:
        return _json({"rows": studio.run_all_rows})

    async def job(request: Request) -> Response:
        j = studio.queue.get(int(request.path_params["job_id"]))
        if j is None:
            return _error(f"no job {request.path_params['job_id']}", 404)
        return _json(j.to_json())

    def view(request: Request) -> Response:  # sync: starlette runs it in a thread (figure building takes ~0.3 s)
        slot = _slot(request)
        cur, prev = slot.current, slot.previous
        payload = view_payload(slot.drive, cur, prev, lane_map=slot.lane_map)
        payload["metrics"] = metrics_table(cur, prev)
        payload["drive"] = {"id": slot.slot_id, "name": slot.drive.name, "description": str(slot.drive.config.get("description", ""))}
        payload["runs"] = {name: ({"run_id": r.run_id, "overrides": {k: params_api.toml_text(v) for k, v in r.overrides.items()},
                                   "wall_s": round(r.wall_s, 3), "notes": r.result.notes,
                                   "rejections": r.result.engine_rejections} if r is not None else None)
                           for name, r in (("current", cur), ("previous", prev))}
        rejected = []
        if cur is not None:
            rep = slot.replayer(cur)
            for i in rep.rejected():
                _, _, reason = rep.engine_decision(i)
                rejected.append({"index": i, "t_s": float(cur.fixes.t_s[i]), "reason": reason})
        payload["rejected"] = rejected
        v = slot.video
        payload["video"] = {"url": f"/video/{slot.slot_id}", "start_t_s": v.start_t_s, "offset_s": v.offset_s,
                            "file": v.path.name} if v is not None else None
        return _json(payload)

    def internals(request: Request) -> Response:
        slot = _slot(request)
        return _json({"figure": internals_figure(slot.drive, slot.current, slot.previous),
                      "run_id": slot.current.run_id if slot.current is not None else 0})

    def epoch(request: Request) -> Response:
        slot = _slot(request)
        if slot.current is None:
            return _error(f"{slot.drive.name} has not been run yet", 409)
        try:
            t_s = float(request.query_params["t_s"])
        except (KeyError, ValueError):
            return _error("give the epoch's time: /api/epoch/<drive>?t_s=<drive clock, s>")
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
        Route("/api/jobs/{job_id:int}", job),
        Route("/api/view/{drive:int}", view),
        Route("/api/epoch/{drive:int}", epoch),
        Route("/api/internals/{drive:int}", internals),
        Route("/video/{drive:int}", video),
    ]
    @contextlib.asynccontextmanager
    async def lifespan(app):
        yield
        studio.queue.shutdown()

    middleware = [Middleware(TrustedHostMiddleware, allowed_hosts=allowed_hosts)] if allowed_hosts else []
    app = Starlette(routes=routes, lifespan=lifespan, middleware=middleware,
                    exception_handlers={NoSuchDrive: lambda request, exc: _error(str(exc), 404)})
    app.state.studio = studio
    return app
