"""rtkdr studio, safe by default (issue 27.1): files only from inside the drive folder, a body limit before parsing,
the Host/Origin check for IPv4, IPv6 and names, the start's token on every API call, no plotly cloud button.

Real uvicorn servers on loopback (127.0.0.1 and ::1) where the socket matters; starlette's TestClient elsewhere.
"""

from __future__ import annotations

import json
import socket
import threading
import time

import pytest

pytest.importorskip("starlette", reason="the studio needs starlette: pip install 'rtkdr[studio]'")
httpx = pytest.importorskip("httpx", reason="starlette's TestClient needs httpx")
uvicorn = pytest.importorskip("uvicorn", reason="the studio needs uvicorn: pip install 'rtkdr[studio]'")

from starlette.testclient import TestClient  # noqa: E402
from test_studio_api import drive_with_video  # noqa: E402

from rtkdr.data import COMMA2K19_DRIVE  # noqa: E402
from rtkdr.io.errors import DriveFormatError  # noqa: E402
from rtkdr.studio.app import create_app  # noqa: E402
from rtkdr.studio.guard import MAX_BODY_BYTES, TOKEN_HEADER, host_name  # noqa: E402
from rtkdr.studio.server import allowed_hosts, page_url  # noqa: E402
from rtkdr.studio.state import Studio  # noqa: E402

BIG_BODY_BYTES = 41_000_000  # the body: every other request waited 12 s for it


@pytest.fixture(scope="module")
def studio():
    st = Studio([COMMA2K19_DRIVE])
    yield st
    st.queue.shutdown()


def serve_in_thread(app, host: str):
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    with socket.socket(family) as s:
        s.bind((host, 0))
        port = s.getsockname()[1]
    srv = uvicorn.Server(uvicorn.Config(app, host=host, port=port, log_level="warning"))
    th = threading.Thread(target=srv.run, daemon=True)
    th.start()
    t_end = time.monotonic() + 20
    while not srv.started:
        assert th.is_alive() and time.monotonic() < t_end, "the studio server did not start"
        time.sleep(0.02)
    return srv, th, port


# ---------- files only from inside the drive folder

def test_video_outside_the_drive_folder_is_refused(tmp_path):
    """drive.toml's video = "/etc/passwd" (before: served at /video/0), '..', or a video.webm symlinked out: refused."""
    from rtkdr.io.drive import load_drive
    from rtkdr.studio.video import drive_video

    for name, named in (("abs", "/etc/passwd"), ("up", "../outside.webm")):
        folder = drive_with_video(tmp_path / name, extra_top=f'video = "{named}"\n')
        (tmp_path / "outside.webm").write_bytes(b"secret")
        with pytest.raises(DriveFormatError, match=r"drive.toml: top level, key 'video' = .*outside the drive folder"):
            Studio([folder])
    folder = drive_with_video(tmp_path / "link")
    (folder / "video.webm").unlink()
    (folder / "video.webm").symlink_to("/etc/passwd")
    with pytest.raises(DriveFormatError, match=r"video.webm: a symlink to /etc/passwd, outside the drive folder"):
        drive_video(load_drive(folder))
    # the video swapped for a symlink out after the start: refused at the request, not served
    folder = drive_with_video(tmp_path / "swap")
    st = Studio([folder])
    try:
        app = create_app(st)
        c = TestClient(app, headers={TOKEN_HEADER: app.state.token})
        assert c.get("/video/0").status_code == 200
        (folder / "video.webm").unlink()
        (folder / "video.webm").symlink_to("/etc/passwd")
        r = c.get("/video/0")
        assert r.status_code == 403 and b"root:" not in r.content and "not a file inside the drive folder" in r.json()["error"]
    finally:
        st.queue.shutdown()


# ---------- body size limit, parsing off the event loop

def test_large_body_refused_unread_and_others_not_blocked(studio):
    """A 41 MB body (before: parsed in the handler, every other request blocked 10-12 s): 413 at once, with a
    Content-Length and chunked alike; a request during the chunked upload is answered in well under a second."""
    app = create_app(studio, allowed_hosts("127.0.0.1", False))
    srv, th, port = serve_in_thread(app, "127.0.0.1")
    base, h = f"http://127.0.0.1:{port}", {TOKEN_HEADER: app.state.token, "content-type": "application/json"}
    try:
        body = b'{"edits": {' + b'"k": "' + b"x" * BIG_BODY_BYTES + b'"}}'
        t = time.perf_counter()
        r = httpx.post(base + "/api/params/check", content=body, headers=h, timeout=30)
        assert r.status_code == 413 and "refused unread" in r.json()["error"]
        assert time.perf_counter() - t < 3.0

        def chunks():
            yield b'{"edits": {"k": "'
            for _ in range(BIG_BODY_BYTES // 65536):
                yield b"x" * 65536
                time.sleep(0.0005)  # a slow client: the upload lasts while the other request is timed
            yield b'"}}'

        got = {}
        up = threading.Thread(target=lambda: got.update(r=httpx.post(base + "/api/params/check", content=chunks(), headers=h, timeout=30)))
        up.start()
        time.sleep(0.1)
        t = time.perf_counter()
        assert httpx.get(base + "/api/drives", headers=h, timeout=30).status_code == 200
        other_s = time.perf_counter() - t
        up.join(30)
        assert got["r"].status_code == 413
        assert other_s < 0.5, other_s
        # just under the limit: parsed (in a worker thread) and answered with what is wrong in it
        near = json.dumps({"edits": {"validation.max_error_m": "0.5"}, "pad": "x" * (MAX_BODY_BYTES - 200)}).encode()
        assert len(near) <= MAX_BODY_BYTES
        assert httpx.post(base + "/api/params/check", content=near, headers=h, timeout=30).status_code == 200
    finally:
        srv.should_exit = True
        th.join(10)


# ---------- Host and Origin, IPv4, IPv6 and names

@pytest.mark.parametrize(("header", "name"), [("127.0.0.1:8050", "127.0.0.1"), ("[::1]:8050", "::1"), ("[::1]", "::1"),
                                              ("LocalHost:80", "localhost"), ("[0:0::1]:1", "::1"), ("[::1", None),
                                              ("a:b:c", None), ("", None), ("host:port", None)])
def test_host_header_parsed(header, name):
    assert host_name(header) == name


@pytest.mark.parametrize("bind", ["127.0.0.1", "::1", "localhost"])
def test_host_and_origin_checked_on_every_loopback_bind(studio, bind):
    """--host ::1 (before: the Host check was off for IPv6), 127.0.0.1 and localhost alike."""
    app = create_app(studio, allowed_hosts(bind, allow_remote=False))
    tok = {TOKEN_HEADER: app.state.token}
    c = TestClient(app, base_url="http://127.0.0.1:8050")
    for host in ("127.0.0.1:8050", "[::1]:8050", "localhost:8050"):
        assert c.get("/api/drives", headers=tok | {"host": host}).status_code == 200, host
    for host in ("rebound.example:8050", "[::2]:8050", "127.0.0.1.nip.io:8050", "[::ffff:7f00:1]:8050", "localhost.evil:8050"):
        r = c.get("/api/drives", headers=tok | {"host": host})
        assert r.status_code == 400 and "is not served here" in r.json()["error"], host
    same = {"host": "127.0.0.1:8050", "origin": "http://127.0.0.1:8050"}
    assert c.post("/api/params/check", json={"edits": {}}, headers=tok | same).status_code == 200
    for origin in ("http://evil.example", "null", "http://127.0.0.1:9999", "file://"):
        r = c.post("/api/params/check", json={"edits": {}}, headers=tok | {"host": "127.0.0.1:8050", "origin": origin})
        assert r.status_code == 403 and "cross-origin" in r.json()["error"], origin


def test_ipv6_bind_refuses_a_foreign_host_over_the_socket(studio):
    """A real server on [::1]: its own name answered, a rebound name 400 (before: every Host served)."""
    app = create_app(studio, allowed_hosts("::1", allow_remote=False))
    srv, th, port = serve_in_thread(app, "::1")
    try:
        url = f"http://[::1]:{port}/api/drives"
        tok = {TOKEN_HEADER: app.state.token}
        assert httpx.get(url, headers=tok, timeout=10).status_code == 200
        assert httpx.get(url, headers=tok | {"host": f"rebound.example:{port}"}, timeout=10).status_code == 400
    finally:
        srv.should_exit = True
        th.join(10)


# ---------- the token

def test_every_api_call_needs_the_start_token(studio):
    app = create_app(studio)
    c = TestClient(app)
    assert create_app(studio).state.token != app.state.token and len(app.state.token) >= 40  # new at every start
    assert c.get("/").status_code == 200 and c.get("/static/studio.js").status_code == 200  # the page: the token is in its URL
    for method, path in (("GET", "/api/drives"), ("GET", "/api/params"), ("POST", "/api/params/check"), ("POST", "/api/run"),
                         ("POST", "/api/run_all"), ("GET", "/api/view/0"), ("GET", "/api/jobs/1"), ("GET", "/video/0"),
                         ("POST", "/api/cancel"), ("GET", "/api/runs/0"), ("POST", "/api/preset/load")):
        for headers in ({}, {TOKEN_HEADER: "wrong"}, {TOKEN_HEADER: app.state.token[:-1]}):
            r = c.request(method, path, json={"drive": 0}, headers=headers)
            assert r.status_code == 403 and "studio token" in r.json()["error"], (method, path, headers)
    assert c.get("/api/drives", headers={TOKEN_HEADER: app.state.token}).status_code == 200
    assert c.get("/api/drives", params={"token": app.state.token}).status_code == 200  # the video element's way
    assert len(studio.queue.active()) == 0  # no refused call started anything


def test_cli_prints_the_url_with_the_token(monkeypatch):
    from typer.testing import CliRunner

    from rtkdr.cli.main import app as cli
    from rtkdr.studio import server

    served = {}
    monkeypatch.setattr(server, "serve", lambda app, **kw: served.update(app=app, **kw))
    res = CliRunner().invoke(cli, ["studio", str(COMMA2K19_DRIVE), "--no-first-run", "--port", "8123"])
    assert res.exit_code == 0, res.output
    token = served["app"].state.token
    assert f"http://127.0.0.1:8123/?token={token}" in res.output.replace("\n", "")
    assert page_url("::1", 8050, "t") == "http://[::1]:8050/?token=t"


# ---------- in Chromium: the page sends the token from its URL; no cloud button, no link out:
# checked in tests/test_studio_runs.py::test_runs_in_chromium (one browser session for both: each costs seconds)
