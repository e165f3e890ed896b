"""The epoch debugger's own route: the fixes of the current run with the engine's verdict, as columns (issue 27).

    GET /api/fixes/<drive>?all=1     every fix (default: the not-applied ones): index, t_s, fix, reason, label,
                                     error_m, threshold_m, passed (of validation.consecutive_epochs), gate_d2,
                                     std_m, std_assumed; "window_needed", "gate_chi2" beside them

    GET /api/plan_detail/<drive>?x0=&x1=&y0=&y1=
                                     the plan's traces inside that window (plane metres) at full resolution, each
                                     decimated to figures.LOD_POINTS: {"traces": {index: {x, y, customdata}}}

Columns, not rows: one list per field (a long drive's 1,400 refused fixes in ~100 kB).
"""

from __future__ import annotations

import math

from starlette.requests import Request
from starlette.responses import JSONResponse, Response
from starlette.routing import Route

from rtkdr.studio.figures import clean


def epochs_routes(studio) -> list[Route]:
    """The routes to add to the app (``create_app``): they share its guard (token, host, size)."""

    def fixes(request: Request) -> Response:  # sync: starlette runs it in a thread
        try:
            slot = studio.slot(int(request.path_params["drive"]))
        except (KeyError, ValueError) as exc:
            return JSONResponse({"error": str(exc)}, status_code=404)
        if slot.current is None:
            return JSONResponse({"error": f"{slot.drive.name} has not been run yet"}, status_code=409)
        every = request.query_params.get("all", "0")
        if every not in ("0", "1"):
            return JSONResponse({"error": "all must be 0 or 1"}, status_code=400)
        run = slot.current
        rep = slot.replayer(run)
        p = run.result.params
        return JSONResponse(clean({"run_id": run.run_id, "columns": rep.table(only_rejected=every == "0"),
                                   "window_needed": p.validation.consecutive_epochs, "gate_chi2": p.ekf.gate_chi2,
                                   "fusion": p.fusion.method}))

    def plan_detail(request: Request) -> Response:  # sync: starlette runs it in a thread
        from rtkdr.studio.figures import plan_detail as detail

        try:
            slot = studio.slot(int(request.path_params["drive"]))
        except (KeyError, ValueError) as exc:
            return JSONResponse({"error": str(exc)}, status_code=404)
        try:
            x0, x1, y0, y1 = (float(request.query_params[k]) for k in ("x0", "x1", "y0", "y1"))
            if not all(map(math.isfinite, (x0, x1, y0, y1))) or not (x0 < x1 and y0 < y1):
                raise ValueError("empty window")
        except (KeyError, ValueError) as exc:
            return JSONResponse({"error": f"give the window: /api/plan_detail/<drive>?x0=&x1=&y0=&y1= (plane metres, x0 < x1, y0 < y1): {exc}"},
                                status_code=400)
        prev = getattr(slot, "baseline", slot.previous)
        out = detail(slot.drive, slot.current, prev, (x0, x1), (y0, y1), lane_map=slot.lane_map)
        return JSONResponse(clean(out | {"run_id": slot.current.run_id if slot.current is not None else 0}))

    return [Route("/api/fixes/{drive}", fixes), Route("/api/plan_detail/{drive}", plan_detail)]
