"""NTRIP as casters expect (issue 28.3): backoff and a stop on refusals, the source table first, ``lost`` while
the link is down, the password from a file / the environment / ~/.netrc and never printed, ``ntrips://`` (TLS).

Against :class:`rtkdr.live.caster.LocalCaster` on 127.0.0.1 (plain and TLS,
with a self-signed certificate made here by ``openssl``). Before: a wrong
NTRIP 2.0 mount point gave 117 connections in 6 s (the caster's ``200`` +
source table was taken for a stream), a wrong password was retried every 2 s
for ever, the status never named the mount point, the CAN corrections flag
said ``fresh`` for 10 s after the link went down, and any URL error printed
the password.
"""

from __future__ import annotations

import base64
import os
import re
import shutil
import socket
import ssl
import subprocess
import sys
import threading
import time

import pytest
from typer.testing import CliRunner

from test_live_common import PtyReceiver, VirtualCan, collect_can_outputs

from rtkdr.cli.main import app
from rtkdr.core.types import GnssFix
from rtkdr.live import LiveConfig, LiveLoop
from rtkdr.live.caster import LocalCaster, synthetic_rtcm
from rtkdr.live.clock import RealClock
from rtkdr.live.feed import fix_sentences
from rtkdr.live.ntrip import MAX_REFUSALS, NtripClient, NtripUrlError, parse_ntrip_url
from rtkdr.live.ntrip_http import sourcetable_mounts
from rtkdr.live.outputs import STATUS_ID, load_output_dbc
from rtkdr.live.status import SourceState

RTKDR = [sys.executable, "-m", "rtkdr.cli.main"]
SECRET = "Zq8vK#Xk3J/Wm7Q"
PIECES = ("Zq8vK", "Xk3J", "Wm7Q")  # none of them may appear in any message
NO_ENV: dict[str, str] = {"NETRC": "/nonexistent/netrc"}  # no env password, no netrc: the URL alone


def _no_secret(text: str) -> None:
    for piece in PIECES:
        assert piece not in text, text


def _client(url, **kw) -> tuple[NtripClient, bytearray]:
    got = bytearray()

    def write(b: bytes) -> bool:
        got.extend(b)
        return True

    spec = parse_ntrip_url(url, env=NO_ENV) if isinstance(url, str) else url
    kw = {"reconnect_min_s": 0.05, "reconnect_max_s": 0.2, "silence_s": 2.0} | kw
    return NtripClient(spec, write, RealClock(), 0.0, lambda o: b"", **kw), got


def _until(pred, what: str, timeout_s: float = 10.0) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if pred():
            return
        time.sleep(0.02)
    raise AssertionError(f"timed out waiting for {what}")


@pytest.mark.parametrize("path, needle", [("u:wrong@{h}/M", "'HTTP/1.1 401 Unauthorized' (check the user and password)"),
                                          ("u:p@{h}/NOPE", "mount point 'NOPE' is not in the caster's source table (it has: M)")])
def test_refusals_back_off_exponentially_then_stop(path, needle):
    with LocalCaster(synthetic_rtcm(5, 1), mount="M", user="u", password="p", period_s=0.05) as caster:
        c, got = _client("ntrip://" + path.format(h=caster.url_host), refused_min_s=0.05, refused_max_s=0.2, max_refusals=5)
        t0 = time.monotonic()
        c.start()
        c.join(10)
        elapsed = time.monotonic() - t0
        n = caster.connections
        time.sleep(0.3)
        assert caster.connections == n  # stopped: no more tries
        table, mount_requests = caster.table_requests, len(caster.requests)
    assert not c.is_alive() and c.state == SourceState.ENDED and c.refusals == 5
    assert list(c.waits) == [0.05, 0.1, 0.2, 0.2]  # doubling to the cap, then the stop
    assert 0.55 <= elapsed < 5.0
    assert "stopped after 5 refusals in a row" in c.last_error and needle in c.last_error, c.last_error
    assert table == 5  # the source table read before each try after a refusal
    assert mount_requests == (0 if "NOPE" in path else 5)  # a mount point not in the table is never asked for
    assert not got
    brief = c.snapshot().brief()
    assert brief.startswith(f"rtcm ended (lost) 0 msgs no corrections yet from {c.mount}, last error: stopped") and "wrong" not in brief


def test_default_backoff_reaches_minutes_and_a_refused_connection_counts():
    c, _ = _client("ntrip://127.0.0.1:2101/M")
    waits = [c.refusal_wait_s(k) for k in range(1, MAX_REFUSALS)]
    assert waits == [5, 10, 20, 40, 80, 160, 300] and sum(waits) >= 600  # ~10 min of tries before the stop
    s = socket.create_server(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()  # nothing listens there now: a port typo
    c, _ = _client(f"ntrip://u:p@127.0.0.1:{port}/M", refused_min_s=0.05, max_refusals=3)
    c.start()
    c.join(5)
    assert c.state == SourceState.ENDED and c.attempts == 3
    assert f"nothing listens on 127.0.0.1:{port} (connection refused" in c.last_error


def test_a_hidden_source_table_still_connects_and_a_drop_is_bridged_without_it():
    frames = synthetic_rtcm(200, seed=2)
    with LocalCaster(frames, mount="M", period_s=0.02, sourcetable=False) as caster:
        c, got = _client(f"ntrip://{caster.url_host}/M")
        c.start()
        try:
            _until(lambda: len(got) > 2000, "corrections")
            caster.drop_clients()
            _until(lambda: c.connects == 2, "the reconnect")
        finally:
            c.stop()
            c.join(5)
    assert caster.table_requests == 1 and len(caster.requests) == 2  # no table read on a reconnect after a stream
    assert c.table_mounts is None and c.refusals == 0


def test_a_caster_process_restart_is_bridged_in_seconds():
    """After a stream, a refused connection is the caster restarting: the short backoff, not a refusal."""
    frames = synthetic_rtcm(300, seed=6)
    first = LocalCaster(frames, mount="M", period_s=0.02)
    port = first.port
    c, got = _client(f"ntrip://127.0.0.1:{port}/M", reconnect_max_s=0.5)
    c.start()
    try:
        _until(lambda: len(got) > 2000, "corrections")
        first.close()  # the caster process goes away: connections are refused meanwhile
        t_down = time.monotonic()
        time.sleep(1.0)
        down_error, down_refusals = c.last_error, c.refusals
        with LocalCaster(frames, mount="M", period_s=0.02, port=port):  # and is back on its port
            _until(lambda: c.connects == 2, "the reconnect", timeout_s=5.0)
            bridged = time.monotonic() - t_down
    finally:
        c.stop()
        c.join(5)
    assert bridged < 2.0 and down_refusals == 0 and c.refusals == 0
    assert "connection refused by 127.0.0.1" in down_error and "restarting" in down_error, down_error


def test_corrections_are_lost_on_can_as_soon_as_the_link_is_down(tmp_path):
    db = load_output_dbc()
    caster = LocalCaster(synthetic_rtcm(400, seed=4), mount="RTKDR", period_s=0.02)
    with PtyReceiver(tmp_path) as rx, VirtualCan() as vcan, collect_can_outputs(vcan.out_channel) as can_out:
        reader_stop = threading.Event()

        def drain() -> None:  # the receiver reads what it is sent
            while not reader_stop.is_set():
                try:
                    os.read(rx.master, 65536)
                except OSError:
                    return

        threading.Thread(target=drain, daemon=True).start()
        cfg = LiveConfig(gnss_url=f"serial://{rx.link}", ntrip_url=f"ntrip://{caster.url_host}/RTKDR", gga_every_s=0,
                         heartbeat_s=0.05, can_out=f"virtual:{vcan.out_channel}", corrections_max_age_s=10.0)
        loop = LiveLoop(cfg)
        try:
            with loop:
                rx.write(fix_sentences(GnssFix(1.7e9, 37.7, -122.4, 10.0, 4)))
                _until(lambda: loop.status().corrections.messages.get(1005, 0) > 5, "corrections")
                t_down = time.monotonic()
                caster.close()  # the caster goes away (and nothing listens any more)
                _until(lambda: loop.status().corrections.state == SourceState.RECONNECTING, "the loss")
                time.sleep(0.3)
                st = loop.status()
                t_seen = time.monotonic()
        finally:
            reader_stop.set()
        status = [db.decode_message(STATUS_ID, m.data, decode_choices=False) for m in can_out.messages()
                  if m.arbitration_id == STATUS_ID]
    assert t_seen - t_down < 3.0 and st.corrections.age_s < 10.0  # the age alone would still say fresh
    assert status[-1]["CORRECTIONS"] == 3  # lost
    assert 1 in [s["CORRECTIONS"] for s in status]  # fresh while connected
    assert "rtcm reconnecting (lost) " in st.summary() and " from RTKDR" in st.summary()


def test_source_table_v1_and_chunked_v2_and_a_host_without_one():
    from rtkdr.live.ntrip_http import read_sourcetable

    table = b"CAS;x;2101;rtkdr\r\nSTR;AAA;a;RTCM 3.3\r\nNET;n\r\nSTR;BBB;b;RTCM 3.3\r\nENDSOURCETABLE\r\n"
    chunked = b"".join(f"{len(p):X}\r\n".encode() + p + b"\r\n" for p in (table[:20], table[20:])) + b"0\r\n\r\n"
    answers = [b"SOURCETABLE 200 OK\r\nContent-Type: text/plain\r\n\r\n" + table,
               b"HTTP/1.1 200 OK\r\nContent-Type: gnss/sourcetable\r\nTransfer-Encoding: chunked\r\n\r\n" + chunked,
               b"HTTP/1.1 404 Not Found\r\n\r\n"]
    got = []
    for answer in answers:
        a, b = socket.socketpair()
        b.sendall(answer[:30])  # the header split across reads
        rest = threading.Timer(0.05, lambda b=b, answer=answer: (b.sendall(answer[30:]), b.close()))
        rest.start()
        a.settimeout(0.2)
        got.append(read_sourcetable(a, threading.Event(), timeout_s=2.0))
        rest.join()
        a.close()
    assert [sourcetable_mounts(t) for _, t in got[:2]] == [["AAA", "BBB"], ["AAA", "BBB"]]
    assert got[2] == ("HTTP/1.1 404 Not Found", None)


@pytest.mark.parametrize("url, needle", [
    (f"ntrip://u:{SECRET}@127.0.0.1:21o1/M", "the port '21o1' must be a number 1-65535"),
    (f"ntrip://u:{SECRET}@127.0.0.1:99999/M", "must be a number 1-65535"),
    (f"http://u:{SECRET}@127.0.0.1:2101/M", "expected ntrip://"),
    (f"ntrips//u:{SECRET}@127.0.0.1:2101/M", "expected ntrip://"),
    (f"ntrip://u:{SECRET}@127.0.0.1:2101/", "host and one mount point"),
    (f"ntrip://u:{SECRET}@:2101/M", "no caster host"),
    (f"ntrip://u:{SECRET}@127.0.0.1/M?ca=/etc/hostname", "?ca= is for ntrips://"),
    (f"ntrips://u:{SECRET}@127.0.0.1/M?ca=/no/such.pem", "no such file"),
    (f"ntrip://u:{SECRET}@127.0.0.1/M?gga=x", "gga must be seconds"),
    (f"ntrip://u:{SECRET}@127.0.0.1/M?version=3", "version must be 1 or 2"),
    (f"ntrip://u:{SECRET}@127.0.0.1/M%20X", "plain ASCII without spaces"),
])
def test_every_url_error_hides_the_password(url, needle):
    with pytest.raises(NtripUrlError) as err:
        parse_ntrip_url(url, env=NO_ENV)
    assert needle in str(err.value), str(err.value)
    _no_secret(str(err.value))


def test_passwords_with_any_character_and_from_file_env_or_netrc(tmp_path):
    u = parse_ntrip_url(f"ntrip://car:{SECRET}@127.0.0.1:2101/MNT?gga=5", env=NO_ENV)
    assert (u.user, u.password, u.host, u.port, u.mount, u.password_source) == ("car", SECRET, "127.0.0.1", 2101, "MNT", "url")
    _no_secret(repr(u) + u.redacted())
    t = parse_ntrip_url(f"ntrips://car:{SECRET}@caster.example/MNT", env=NO_ENV)
    assert t.tls and t.port == 443 and t.redacted() == "ntrips://car:***@caster.example:443/MNT"
    pw = tmp_path / "pw"
    pw.write_text(SECRET + "\nignored\n")
    f = parse_ntrip_url("ntrip://car@127.0.0.1/M", password_file=pw, env={"RTKDR_NTRIP_PASSWORD": "other", **NO_ENV})
    assert (f.password, f.password_source) == (SECRET, "file")  # the file before the environment
    e = parse_ntrip_url("ntrip://car@127.0.0.1/M", env={"RTKDR_NTRIP_PASSWORD": SECRET, **NO_ENV})
    assert (e.password, e.password_source) == (SECRET, "env")
    rc = tmp_path / "netrc"
    rc.write_text(f"machine 127.0.0.1 login car password {SECRET}\n")
    rc.chmod(0o600)
    n = parse_ntrip_url("ntrip://127.0.0.1/M", env={"NETRC": str(rc)})
    assert (n.user, n.password, n.password_source) == ("car", SECRET, "netrc")  # the login too
    assert parse_ntrip_url("ntrip://bus@127.0.0.1/M", env={"NETRC": str(rc)}).password == ""  # another login: not used
    errors = []
    for kwargs in ({"url": f"ntrip://car:{SECRET}@127.0.0.1/M", "password_file": pw},  # both: ambiguous
                   {"url": "ntrip://car@127.0.0.1/M", "password_file": tmp_path / "missing"},
                   {"url": "ntrip://car@127.0.0.1/M", "password_file": tmp_path / "empty"}):
        (tmp_path / "empty").write_text("\n")
        with pytest.raises(NtripUrlError) as err:
            parse_ntrip_url(kwargs.pop("url"), env=NO_ENV, **kwargs)
        errors.append(str(err.value))
    rc.write_text(f"machine 127.0.0.1 login car password {SECRET} bogus\n")
    with pytest.raises(NtripUrlError) as err:
        parse_ntrip_url("ntrip://127.0.0.1/M", env={"NETRC": str(rc)})
    errors.append(str(err.value))
    assert "give it once" in errors[0] and "cannot read" in errors[1] and "first line is empty" in errors[2]
    assert errors[3].startswith(f"{rc}:") and errors[3].endswith(": not a valid netrc line"), errors[3]
    for text in errors:
        _no_secret(text)


def test_cli_url_error_and_password_file_session(tmp_path):
    r = CliRunner().invoke(app, ["live", "--gnss", "tcp://127.0.0.1:9", "--ntrip", f"ntrip://u:{SECRET}@127.0.0.1:21o1/M"])
    assert r.exit_code == 2 and r.exception is not None and isinstance(r.exception, SystemExit), r.output
    assert "must be a number" in r.output and len(r.output.strip().splitlines()) <= 3, r.output  # one (wrapped) red line
    _no_secret(r.output)
    pw = tmp_path / "pw"
    pw.write_text(SECRET + "\n")
    with LocalCaster(synthetic_rtcm(50, 1), mount="M", user="u", password=SECRET, period_s=0.05) as caster:
        srv = socket.create_server(("127.0.0.1", 0))  # a TCP receiver that takes the corrections
        res = CliRunner().invoke(app, ["live", "--gnss", f"tcp://127.0.0.1:{srv.getsockname()[1]}", "--ntrip",
                                       f"ntrip://u@{caster.url_host}/M", "--ntrip-password-file", str(pw), "--duration-s", "1"])
        srv.close()
        requests = list(caster.requests)
    assert res.exit_code == 0, res.output
    token = base64.b64encode(f"u:{SECRET}".encode())
    assert requests and b"Authorization: Basic " + token in requests[0]  # the file's password, verbatim
    assert re.search(r"rtcm connected [1-9][0-9]* msgs age [0-9.]+ s from M", " ".join(res.output.split())), res.output
    _no_secret(res.output)


@pytest.fixture(scope="module")
def tls_cert(tmp_path_factory):
    if shutil.which("openssl") is None:
        pytest.skip("openssl not installed")
    d = tmp_path_factory.mktemp("tls")
    subprocess.run(["openssl", "req", "-x509", "-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1", "-nodes",
                    "-keyout", str(d / "key.pem"), "-out", str(d / "cert.pem"), "-days", "1", "-subj", "/CN=127.0.0.1",
                    "-addext", "subjectAltName=IP:127.0.0.1"], check=True, capture_output=True, timeout=30)
    ctx = ssl.SSLContext(ssl.PROTOCOL_TLS_SERVER)
    ctx.load_cert_chain(d / "cert.pem", d / "key.pem")
    return d / "cert.pem", ctx


def test_ntrips_over_tls(tls_cert):
    cert, server_ctx = tls_cert
    frames = synthetic_rtcm(30, seed=9)
    with LocalCaster(frames, mount="M", user="u", password=SECRET, period_s=0.02, loop=False, tls=server_ctx) as caster:
        c, got = _client(f"ntrips://u:{SECRET.replace('#', '%23')}@{caster.url_host}/M?ca={cert}")
        c.start()
        try:
            _until(lambda: caster.sent_frames == len(frames) and len(got) >= len(caster.sent_bytes), "the TLS stream")
        finally:
            c.stop()
            c.join(5)
        assert bytes(got) == bytes(caster.sent_bytes) and c.connects == 1 and caster.table_requests == 1
        untrusted, _ = _client(f"ntrips://u:p@{caster.url_host}/M", max_refusals=1)  # the system's CAs only
        plain, _ = _client(f"ntrip://u:p@{caster.url_host}/M", max_refusals=1)  # plain text to a TLS caster
        for k in (untrusted, plain):
            k.start()
            k.join(10)
    with LocalCaster(frames, mount="M") as plain_caster:
        to_plain, _ = _client(f"ntrips://{plain_caster.url_host}/M?ca={cert}", max_refusals=1)
        to_plain.start()
        to_plain.join(10)
    assert untrusted.state == SourceState.ENDED and "is not trusted" in untrusted.last_error and "?ca=" in untrusted.last_error
    assert plain.state == SourceState.ENDED and "without an answer" in plain.last_error, plain.last_error
    assert to_plain.state == SourceState.ENDED and "TLS handshake" in to_plain.last_error
    with pytest.raises(NtripUrlError, match=r"\?ca=.*: not a PEM certificate"):
        _client(f"ntrips://u:{SECRET}@127.0.0.1/M?ca={cert.parent / 'key.pem'}")  # a key, not a certificate
