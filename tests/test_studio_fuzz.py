"""Every studio endpoint fuzzed (hypothesis): any body, path or query is answered 4xx with a message or 2xx, never 500.

While fuzzing, a job that holds every drive keeps the queue busy, so a valid run or run all is refused (409) after it
is fully checked: the fuzz exercises every check without replaying drives in the background.
"""

from __future__ import annotations

import json
import threading

import pytest

pytest.importorskip("starlette", reason="the studio needs starlette: pip install 'rtkdr[studio]'")
pytest.importorskip("httpx", reason="starlette's TestClient needs httpx")
hypothesis = pytest.importorskip("hypothesis")

from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402
from starlette.testclient import TestClient  # noqa: E402

from rtkdr.data import COMMA2K19_DRIVE  # noqa: E402
from rtkdr.studio.app import create_app  # noqa: E402
from rtkdr.studio.guard import TOKEN_HEADER  # noqa: E402
from rtkdr.studio.server import allowed_hosts  # noqa: E402
from rtkdr.studio.state import Studio  # noqa: E402

POSTS = ("/api/params/check", "/api/preset/load", "/api/preset", "/api/run", "/api/run_all", "/api/cancel", "/api/baseline")
GETS = ("/api/jobs/{}", "/api/runs/{}", "/api/view/{}", "/api/epoch/{}", "/api/fixes/{}", "/api/plan_detail/{}", "/api/internals/{}", "/video/{}", "/static/{}")
KEYS = ("drive", "edits", "toml", "name", "run_id")
PARAM_KEYS = ("validation.max_error_m", "gnss.heading_fixes", "fusion.method", "projection.crs", "slope.enabled", "nope.key")
# what the issue names: null, a list, an object, Infinity, 5000-digit numbers, nesting deeper than the stack
HOSTILE_RAW = (b"null", b"[]", b"[1, 2]", b'{"drive": Infinity}', b'{"drive": NaN}', b'{"drive": -Infinity}',
               b'{"drive": ' + b"9" * 5000 + b"}", b'{"drive": 1e5000}', b'{"drive": 0.5}', b'{"drive": true}',
               b'{"edits": {"validation.max_error_m": ' + b"1" * 5000 + b"}}", b"[" * 100_000 + b"]" * 100_000,
               b'{"edits": ' + b'{"a": ' * 50_000 + b"1" + b"}" * 50_001, b"\xff\xfe", b"", b"{", b'"text"',
               b'{"toml": "a = ' + b"[" * 50_000 + b"]" * 50_000 + b'"}', b'{"toml": "a = ' + b"1" * 5000 + b'"}',
               b'{"edits": {"projection.crs": "EPSG:4326"}}', b'{"edits": {"projection.crs": "no such crs"}}',
               b'{"drive": 0, "edits": {"validation.max_error_m": "' + b"[" * 3000 + b'"}}')
PATH_VALUES = ("0", "1", "7", "-1", "9" * 5000, "0x1", "1.5", "inf", "nan", "%00", "..%2F..%2Fetc%2Fpasswd", "studio.js", "plotly.min.js", "")

json_values = st.recursive(
    st.none() | st.booleans() | st.integers() | st.integers(min_value=10 ** 30, max_value=10 ** 60)
    | st.floats(allow_nan=True, allow_infinity=True) | st.text(max_size=30) | st.sampled_from(PARAM_KEYS),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=10) | st.sampled_from(PARAM_KEYS), inner, max_size=4),
    max_leaves=12)
bodies = (st.dictionaries(st.sampled_from(KEYS), json_values, max_size=4)
          | st.fixed_dictionaries({"drive": json_values, "edits": st.dictionaries(st.sampled_from(PARAM_KEYS), json_values, max_size=3)})
          | json_values)


@pytest.fixture(scope="module")
def fuzzed():
    studio = Studio([COMMA2K19_DRIVE])
    studio.run_now(studio.slots[0], {})  # one run: the epoch, runs and view routes have something to answer with
    release = threading.Event()
    # holds every drive (drive=None) and ignores cancel: each valid run / run all is refused once checked
    studio.queue.submit("run_all", "fuzz blocker", lambda job: release.wait(120), drive=None)
    app = create_app(studio, allowed_hosts("127.0.0.1", False))
    with TestClient(app, base_url="http://127.0.0.1:8050", headers={TOKEN_HEADER: app.state.token}) as client:
        yield client, studio
    release.set()
    studio.queue.shutdown()


def answered_with_a_message(r) -> None:
    assert r.status_code < 500, (r.request.method, str(r.request.url)[:200], r.status_code, r.text[:300])
    if r.status_code >= 400:
        body = r.json()
        assert isinstance(body.get("error"), str) and len(body["error"]) > 5, r.text[:200]


@pytest.mark.parametrize("path", POSTS)
def test_hostile_bodies_are_4xx_with_a_message(fuzzed, path):
    client, studio = fuzzed
    for raw in HOSTILE_RAW:
        r = client.post(path, content=raw, headers={"content-type": "application/json"})
        answered_with_a_message(r)
        if path in ("/api/run", "/api/run_all") and raw.startswith((b"null", b"[", b'{"drive": ' + b"9" * 50, b'{"drive": Inf')):
            assert r.status_code == 400
    assert len(studio.queue.active()) == 1  # the blocker only: nothing was queued


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(path=st.sampled_from(POSTS), body=bodies)
def test_fuzzed_json_bodies(fuzzed, path, body):
    client, _ = fuzzed
    raw = json.dumps(body, allow_nan=True).encode()  # Infinity / NaN as Python writes them: not JSON, refused
    answered_with_a_message(client.post(path, content=raw, headers={"content-type": "application/json"}))


@settings(max_examples=50, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(route=st.sampled_from(GETS), value=st.sampled_from(PATH_VALUES) | st.text(alphabet="0123456789-.xe", max_size=12),
       t_s=st.sampled_from(["", "nan", "inf", "-inf", "1e400", "9" * 5000, "abc"]) | st.floats().map(repr))
def test_fuzzed_paths_and_queries(fuzzed, route, value, t_s):
    client, _ = fuzzed
    query = {"epoch": "?t_s=" + t_s, "fixes": "?all=" + t_s, "plan_detail": f"?x0={t_s}&x1=1e9&y0=-1e9&y1={t_s}"}
    url = route.format(value) + next((q for k, q in query.items() if k in route), "")
    r = client.get(url)
    if route.startswith(("/static/", "/video/")):
        assert r.status_code < 500, (url[:100], r.status_code)
    else:
        answered_with_a_message(r)


def test_every_route_of_the_app_is_fuzzed(fuzzed):
    """A route added later without a line here fails this test (so it is fuzzed too)."""
    client, _ = fuzzed
    from starlette.routing import Route

    paths = {r.path for r in client.app.routes if isinstance(r, Route)}
    covered = set(POSTS) | {g.replace("{}", "{drive}").replace("jobs/{drive}", "jobs/{job_id}").replace("static/{drive}", "static/{name}") for g in GETS}
    assert paths - covered <= {"/", "/favicon.ico", "/api/drives", "/api/params", "/api/run_all"}, paths - covered


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(host=st.sampled_from(["127.0.0.1:8050", "[::1]:8050", "localhost:8050", "[::1", "[::1]x", ":8050", "a:b:c", "LOCALHOST"])
       | st.text(alphabet=st.characters(min_codepoint=33, max_codepoint=126), max_size=30),
       origin=st.none() | st.sampled_from(["null", "http://127.0.0.1:8050", "file://", "http://evil.example"]) | st.text(alphabet=st.characters(min_codepoint=32, max_codepoint=126), max_size=30))
def test_fuzzed_host_and_origin_headers(fuzzed, host, origin):
    """Any Host / Origin header: 200 only for a loopback name of the bind, with no Origin or the page's own."""
    client, _ = fuzzed
    from rtkdr.studio.guard import host_name

    headers = {"host": host} | ({"origin": origin} if origin is not None else {})
    r = client.get("/api/drives", headers=headers)
    answered_with_a_message(r)
    if r.status_code == 200:
        assert host_name(host) in {"127.0.0.1", "::1", "localhost"}
        from urllib.parse import urlsplit

        assert origin is None or (urlsplit(origin).scheme in ("http", "https") and urlsplit(origin).netloc.lower() == host.lower())
