"""A bench session of ``rtkdr live`` as on the car: pty receiver, local NTRIP caster, CAN over udp_multicast.

    sudo .venv/bin/python benchmarks/live_session.py [--duration-s 600] [--seed 1]

Everything runs inside a network namespace the script creates (``ip netns``,
root; only ``lo``, with multicast routed to it, so python-can's udp_multicast
never leaves the machine). In real time, from the host clock:

* the vehicle: the simulator's ``open-highway`` drive (10 min, RTK fixed
  most of the way, two overpasses and a tunnel), its times moved to now;
  wheel speeds and yaw rate encoded with the comma2k19 RAV4 DBC and sent on
  ``udp_multicast`` at their sample times;
* the receiver: a pty; its fixes (GGA/RMC/GST) written 50 ms after their
  time of validity; what rtkdr writes to it (the RTCM) is read back and
  compared with what the caster sent;
* the caster: :class:`rtkdr.live.caster.LocalCaster` on 127.0.0.1, 1 Hz
  synthetic RTCM3 (seeded; no recording ships with rtkdr);
* ``rtkdr live`` as a process (``--ntrip``, ``--can-out udp_multicast``,
  ``--nmea-out``, ``--record``), consumers reading its NMEA and CAN output.

At 40 % of the duration rtkdr gets SIGTERM (a systemd stop), at 75 % kill -9
(a power cut); each time it is started again (a new record) while the car
and the caster go on. Each record is replayed with ``rtkdr run``'s code.
Latency = host UTC when the consumer has the RTKDR_STATUS frame minus the
time the wheel frame of that step was sent (the step's TIME_OF_DAY is the
instant the sample describes, i.e. the frame's stamp minus the vehicle's
``wheel_latency_s``, which is added back): bus in, fusion, bus out.
Prints a PASS/FAIL table; exit 1 on any FAIL, 2 if it cannot run here.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import select
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
import tty
import uuid
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "src" / "rtkdr" / "data" / "comma2k19-rav4-highway"
IN_GROUP, OUT_GROUP, IN_PORT, OUT_PORT = "239.74.163.12", "239.74.163.13", 43213, 43214
RECEIVER_LATENCY_S = 0.05
TARGET_P99_MS = 20.0  # bus in -> fusion -> bus out, over udp_multicast, Python on a loaded 2-core machine
TARGET_MAX_CORR_AGE_S = 3.0
KPH = 3.6


def outer(args: argparse.Namespace) -> int:
    if os.geteuid() != 0 or shutil.which("ip") is None:
        print("live_session: needs root and iproute2 (it creates a network namespace for udp_multicast)")
        return 2
    ns = f"rtkdr-bench-{uuid.uuid4().hex[:6]}"
    if subprocess.run(["ip", "netns", "add", ns]).returncode != 0:
        print("live_session: ip netns add failed")
        return 2
    try:
        for cmd in (["ip", "link", "set", "lo", "up"], ["ip", "route", "add", "224.0.0.0/4", "dev", "lo"]):
            subprocess.run(["ip", "netns", "exec", ns, *cmd], check=True)
        return subprocess.run(["ip", "netns", "exec", ns, sys.executable, __file__, "--inner", *sys.argv[1:]]).returncode
    finally:
        subprocess.run(["ip", "netns", "del", ns])


# ---------------------------------------------------------------------------- the car
def build_inputs(seed: int, duration_s: float, t_start: float, folder: Path):
    """(fixes, frames, drive.toml path): the simulated drive moved to t_start, as receiver fixes and CAN frames."""
    import cantools

    from rtkdr.core.types import GnssFix
    from rtkdr.sim.drive import simulate

    sim = simulate("open-highway", seed=seed)
    g, w, y = (sim.tables[n].columns for n in ("gnss.csv", "wheels.csv", "yaw_rate.csv"))
    t0 = float(min(g["t_s"][0], w["t_s"][0]))
    shift = t_start - t0
    col = lambda tab, name: tab[name] if name in tab else np.full(len(tab["t_s"]), math.nan)  # noqa: E731
    fixes = []
    for i in range(len(g["t_s"])):
        t = float(g["t_s"][i]) + shift
        if t - t_start > duration_s:
            break
        fixes.append(GnssFix(t, float(g["lat_deg"][i]), float(g["lon_deg"][i]), float(col(g, "height_m")[i]),
                             int(col(g, "fix")[i]) if math.isfinite(col(g, "fix")[i]) else 1, float(col(g, "h_std_m")[i]),
                             float(col(g, "std_north_m")[i]), float(col(g, "std_east_m")[i]), float(col(g, "num_sv")[i]),
                             float(col(g, "hdop")[i]), float(col(g, "speed_mps")[i]), math.radians(float(col(g, "course_deg")[i]))))
    db = cantools.database.load_file(DATA / "toyota_new_mc_pt_generated.dbc", strict=False)
    ws, kin = db.get_message_by_name("WHEEL_SPEEDS"), db.get_message_by_name("KINEMATICS")
    frames = []
    yaw_t, yaw_v = y["t_s"] + shift, y["yaw_rate_dps"]
    for i in range(len(w["t_s"])):
        t = float(w["t_s"][i]) + shift
        if t - t_start > duration_s:
            break
        v = {f"WHEEL_SPEED_{k}": float(np.clip(w[f"{k.lower()}_mps"][i] * KPH, -67.0, 250.0)) for k in ("FL", "FR", "RL", "RR")}
        v.update({f"WHEEL_SPEED_{k}_FAULT": 0 for k in ("FL", "FR", "RL", "RR")})
        frames.append((t, ws.frame_id, ws.encode(v, strict=False)))
    for i in range(len(yaw_t)):
        t = float(yaw_t[i])
        if t - t_start > duration_s:
            break
        frames.append((t, kin.frame_id, kin.encode({"YAW_RATE": float(np.clip(yaw_v[i], -120.0, 120.0)), "ACCEL_X": 0.0, "ACCEL_Y": 0.0}, strict=False)))
    frames.sort(key=lambda f: (f[0], 0 if f[1] == kin.frame_id else 1))  # yaw before wheels on equal stamps
    vehicle = sim.drive_toml.get("vehicle", {})
    toml = [f'name = "bench-session"', "", "[vehicle]"] + [f"{k} = {v!r}" for k, v in vehicle.items() if isinstance(v, (int, float))]
    toml += ["", "[can]", f'dbc = "{DATA / "toyota_new_mc_pt_generated.dbc"}"', 'channel = "can0"']
    toml += [f'wheel_speed_{k.lower()} = {{ message = "WHEEL_SPEEDS", signal = "WHEEL_SPEED_{k}", unit = "kph" }}' for k in ("FL", "FR", "RL", "RR")]
    toml += ['yaw_rate = { message = "KINEMATICS", signal = "YAW_RATE", unit = "deg/s", sign = 1 }']
    path = folder / "drive.toml"
    path.write_text("\n".join(toml) + "\n")
    return fixes, frames, path, float(vehicle.get("wheel_latency_s", 0.0))


class Car(threading.Thread):
    """Sends the CAN frames and writes the receiver's fixes at their host-clock times."""

    def __init__(self, fixes, frames, master_fd: int):
        super().__init__(name="bench-car")
        import can

        self.bus = can.Bus(interface="udp_multicast", channel=IN_GROUP, port=IN_PORT)
        self.can = can
        self.fixes, self.frames, self.fd = fixes, frames, master_fd
        self.stop_event = threading.Event()
        self.sent_frames = self.sent_fixes = 0

    def run(self) -> None:
        from rtkdr.live.feed import fix_sentences

        events = [(t, 0, fid, data) for t, fid, data in self.frames]
        events += [(g.t_s + RECEIVER_LATENCY_S, 1, g, None) for g in self.fixes]
        events.sort(key=lambda e: (e[0], e[1]))
        for t, kind, a, b in events:
            while not self.stop_event.is_set():
                wait = t - time.time()
                if wait <= 0:
                    break
                self.stop_event.wait(min(wait, 0.2))
            if self.stop_event.is_set():
                break
            if kind == 0:
                self.bus.send(self.can.Message(timestamp=t, arbitration_id=a, is_extended_id=False, data=b))
                self.sent_frames += 1
            else:
                os.write(self.fd, fix_sentences(a))
                self.sent_fixes += 1
        self.bus.shutdown()


class PortReader(threading.Thread):
    """What rtkdr writes to the receiver (the RTCM corrections)."""

    def __init__(self, fd: int):
        super().__init__(name="bench-port")
        self.fd, self.data, self.stop_event = fd, bytearray(), threading.Event()

    def run(self) -> None:
        while not self.stop_event.is_set():
            if select.select([self.fd], [], [], 0.1)[0]:
                self.data += os.read(self.fd, 65536)


class CanConsumer(threading.Thread):
    """Reads rtkdr's CAN output; latency = host UTC at receipt - RTKDR_STATUS.TIME_OF_DAY."""

    def __init__(self, wheel_latency_s: float):
        super().__init__(name="bench-can-out")
        self.wheel_latency_s = wheel_latency_s
        import can

        from rtkdr.live.outputs import GNSS_ID, MOTION_ID, STATUS_ID, load_output_dbc

        self.bus = can.Bus(interface="udp_multicast", channel=OUT_GROUP, port=OUT_PORT)
        self.db = load_output_dbc()
        self.ids = (STATUS_ID, MOTION_ID, GNSS_ID)
        self.stop_event = threading.Event()
        self.latency_ms: list[float] = []
        self.modes: dict[int, int] = {}
        self.corr_age: list[float] = []
        self.frames = 0
        self.recv_times: list[float] = []

    def run(self) -> None:
        status_id, motion_id, gnss_id = self.ids
        while not self.stop_event.is_set():
            m = self.bus.recv(timeout=0.2)
            if m is None:
                continue
            now = time.time()
            self.frames += 1
            if m.arbitration_id == status_id:
                d = self.db.decode_message(status_id, m.data, decode_choices=False)
                tod = d["TIME_OF_DAY"]
                lat = ((now % 86400.0) - tod - self.wheel_latency_s) * 1e3
                if lat < -43_200_000:
                    lat += 86_400_000  # midnight
                self.latency_ms.append(lat)
                self.recv_times.append(now)
            elif m.arbitration_id == motion_id:
                mode = self.db.decode_message(motion_id, m.data, decode_choices=False)["MODE"]
                self.modes[mode] = self.modes.get(mode, 0) + 1
            elif m.arbitration_id == gnss_id:
                self.corr_age.append(self.db.decode_message(gnss_id, m.data)["CORR_AGE"])
        self.bus.shutdown()


class NmeaConsumer(threading.Thread):
    def __init__(self, port: int):
        super().__init__(name="bench-nmea")
        self.port, self.stop_event = port, threading.Event()
        self.gga, self.gga_age = 0, []

    def run(self) -> None:
        while not self.stop_event.is_set():
            try:
                s = socket.create_connection(("127.0.0.1", self.port), timeout=1)
            except OSError:
                self.stop_event.wait(0.2)  # rtkdr (re)starting
                continue
            s.settimeout(0.5)
            buf = b""
            while not self.stop_event.is_set():
                try:
                    chunk = s.recv(65536)
                except socket.timeout:
                    continue
                except OSError:
                    break
                if not chunk:
                    break
                buf += chunk
                *lines, buf = buf.split(b"\r\n")
                for ln in lines:
                    if ln.startswith(b"$GNGGA"):
                        self.gga += 1
                        f = ln.split(b",")
                        if len(f) > 13 and f[13]:
                            self.gga_age.append(float(f[13]))
            s.close()


# ---------------------------------------------------------------------------- rtkdr
def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start_rtkdr(link: Path, drive_toml: Path, caster_port: int, nmea_port: int, rec: Path, log: Path) -> subprocess.Popen:
    cmd = [sys.executable, "-m", "rtkdr.cli.main", "live", "--gnss", f"serial://{link}",
           "--can", f"udp_multicast:{IN_GROUP}?port={IN_PORT}", "--can-out", f"udp_multicast:{OUT_GROUP}?port={OUT_PORT}&hop_limit=0",
           "--drive-config", str(drive_toml), "--ntrip", f"ntrip://car:secret@127.0.0.1:{caster_port}/BENCH",
           "--gga-every-s", "5", "--nmea-out", f"tcp://127.0.0.1:{nmea_port}", "--record", str(rec)]
    calib = rec.parent / "calib.json"  # as a service would: start from the last saved calibration, save on stop
    if calib.exists():
        cmd += ["--calib", str(calib)]
    cmd += ["--save-calib", str(calib)]
    return subprocess.Popen(cmd, stdout=open(log, "w"), stderr=subprocess.STDOUT)


CSV_RESOLUTION_M = 1.5e-4  # east_m / north_m are written with 4 decimals: a replay equal to that is identical


def replay_check(rec: Path) -> dict:
    """Replay a record with rtkdr run's code: rows, identical rows, max horizontal difference."""
    from rtkdr.io.drive import load_drive
    from rtkdr.io.track import read_track_csv
    from rtkdr.replay import params_for_drive, run_drive

    from rtkdr.io.calib import load_calibration

    live = read_track_csv(rec / "track.csv")
    drive = load_drive(rec)
    calib = rec / "calib_start.json"  # the README's replay command: the start calibration of the session
    track = run_drive(drive, params_for_drive(drive), calibration=load_calibration(calib) if calib.exists() else None).track
    n = min(len(live), len(track))
    de = np.asarray(track.east_m[:n]) - np.asarray(live.east_m[:n])
    dn = np.asarray(track.north_m[:n]) - np.asarray(live.north_m[:n])
    d = np.hypot(de, dn)
    ok = np.isfinite(d)
    same = int(np.count_nonzero(d[ok] <= CSV_RESOLUTION_M)) + int(np.count_nonzero(~ok))  # the track CSV keeps 0.1 mm
    return {"live_rows": len(live), "replay_rows": len(track), "identical": same, "max_diff_m": float(np.max(d[ok])) if ok.any() else 0.0}


def inner(args: argparse.Namespace) -> int:
    from rtkdr.live.caster import LocalCaster, synthetic_rtcm

    work = Path(tempfile.mkdtemp(prefix="rtkdr-live-session-"))
    duration = args.duration_s
    t_start = math.ceil(time.time()) + 4.0
    fixes, frames, drive_toml, wheel_latency_s = build_inputs(args.seed, duration, t_start, work)
    master, slave = os.openpty()
    tty.setraw(slave)
    link = work / "receiver"
    os.symlink(os.ttyname(slave), link)
    caster = LocalCaster(synthetic_rtcm(int(duration) + 60, seed=args.seed), mount="BENCH", user="car", password="secret",
                         period_s=1.0, per_epoch=2)
    nmea_port = free_port()
    port = PortReader(master)
    can_out = CanConsumer(wheel_latency_s)
    nmea = NmeaConsumer(nmea_port)
    for t in (port, can_out, nmea):
        t.start()
    runs = []
    rec = work / "rec1"
    proc = start_rtkdr(link, drive_toml, caster.port, nmea_port, rec, work / "rtkdr1.log")
    car = Car(fixes, frames, master)
    car.start()
    plan = [(0.40, "sigterm"), (0.75, "kill -9"), (1.0, "sigterm")]
    wall0 = time.monotonic()
    print(f"bench session: {duration:.0f} s, {len(frames)} CAN frames, {len(fixes)} fixes, work dir {work}", flush=True)
    try:
        for k, (frac, how) in enumerate(plan):
            while time.monotonic() - wall0 < frac * duration + 4.0 and car.is_alive():
                time.sleep(0.5)
            if how == "sigterm":
                proc.send_signal(signal.SIGTERM)
            else:
                proc.kill()
            rc = proc.wait(30)
            runs.append({"record": rec, "how": how, "rc": rc, "at_s": time.monotonic() - wall0})
            print(f"  {how} at {time.monotonic() - wall0:.0f} s: exit {rc}", flush=True)
            if k + 1 < len(plan):
                rec = work / f"rec{k + 2}"
                proc = start_rtkdr(link, drive_toml, caster.port, nmea_port, rec, work / f"rtkdr{k + 2}.log")
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        car.stop_event.set()
        car.join(10)
        time.sleep(0.5)
        for t in (port, can_out, nmea):
            t.stop_event.set()
            t.join(10)
        caster.close()
    wall = time.monotonic() - wall0

    # --- figures
    lat = np.asarray(can_out.latency_ms)
    rt = np.asarray(can_out.recv_times)
    steady = lat[(rt > rt[0] + 5.0)] if len(rt) else lat
    sets_per_s = len(lat) / wall if wall > 0 else 0.0
    rtcm_ok = bytes(caster.sent_bytes).startswith(bytes(port.data)) or bytes(port.data) in bytes(caster.sent_bytes)
    ages = np.asarray(can_out.corr_age)
    ages_valid = ages[ages < 102.0]
    replays = []
    for r in runs:
        try:
            replays.append(replay_check(r["record"]) | {"how": r["how"], "rc": r["rc"]})
        except Exception as exc:  # noqa: BLE001 - a record that does not replay is the finding: report it
            replays.append({"how": r["how"], "rc": r["rc"], "error": f"{type(exc).__name__}: {exc}"})
    rows = []

    def row(name: str, value: str, target: str, ok: bool) -> None:
        rows.append((name, value, target, "PASS" if ok else "FAIL"))

    p50, p99, mx = (np.percentile(steady, 50), np.percentile(steady, 99), float(steady.max())) if len(steady) else (math.nan,) * 3
    row("output latency p50 / p99 / max", f"{p50:.2f} / {p99:.2f} / {mx:.1f} ms", f"p99 < {TARGET_P99_MS:g} ms", p99 < TARGET_P99_MS)
    row("CAN output sets", f"{len(lat)} ({sets_per_s:.1f}/s over {wall:.0f} s)", "> 40/s (50 Hz wheels, restarts)", sets_per_s > 40)
    row("NMEA GGA to the TCP client", f"{nmea.gga} ({nmea.gga / wall:.1f}/s)", "> 30/s (none in init)", nmea.gga / wall > 30)
    row("RTCM at the receiver == caster bytes", f"{len(port.data)} of {len(caster.sent_bytes)} bytes, contiguous={rtcm_ok}",
        "a contiguous part, > 90 %", rtcm_ok and len(port.data) > 0.9 * len(caster.sent_bytes) - 4096)
    row("corrections age (CAN, p99 / max)", f"{np.percentile(ages_valid, 99):.1f} / {ages_valid.max():.1f} s" if len(ages_valid) else "none",
        f"max < {TARGET_MAX_CORR_AGE_S:g} s", bool(len(ages_valid)) and ages_valid.max() < TARGET_MAX_CORR_AGE_S)
    row("GGA uploads to the caster (VRS)", f"{len(caster.gga)}", f"~ every 5 s: > {duration / 5 * 0.7:.0f}", len(caster.gga) > duration / 5 * 0.7)
    mode_names = {0: "init", 1: "gnss", 2: "blend", 3: "dr", 4: "gnss-only"}
    n_modes = sum(can_out.modes.values())
    row("modes seen on CAN", ", ".join(f"{mode_names.get(k, k)} {v}" for k, v in sorted(can_out.modes.items())),
        "gnss + blend > 70 %", can_out.modes.get(1, 0) + can_out.modes.get(2, 0) > 0.7 * n_modes)
    notes = []
    for r in replays:
        if "error" in r:
            row(f"record after {r['how']} replays", r["error"][:60], "replays", False)
            continue
        clean = r["how"] == "sigterm"
        ok_rc = (r["rc"] == 0) if clean else (r["rc"] == -signal.SIGKILL)
        row(f"record after {r['how']} (exit {r['rc']}) replays", f"{r['live_rows']} live rows, replay {r['replay_rows']}",
            "every live row", ok_rc and r["replay_rows"] >= r["live_rows"] > 0)
        row(f"record after {r['how']}: identical rows", f"{r['identical']} of {r['live_rows']}, max {r['max_diff_m'] * 100:.2f} cm apart",
            "all (arrival.csv order, 0.1 mm CSV)", r["identical"] == r["live_rows"] > 0)
    w = max(len(r[0]) for r in rows)
    v = max(len(r[1]) for r in rows)
    print(f"\nrtkdr live bench session ({wall:.0f} s wall; pty receiver, local NTRIP caster, udp_multicast CAN in a netns)")
    print(f"{'check':<{w}}  {'measured':<{v}}  target  result")
    for name, value, target, res in rows:
        print(f"{name:<{w}}  {value:<{v}}  {target}  {res}")
    if notes:
        print("\n".join(notes))
    (work / "summary.json").write_text(json.dumps({"rows": rows, "replays": replays}, default=str, indent=1))
    print(f"(work dir kept: {work})")
    os.close(master)
    os.close(slave)
    return 0 if all(r[3] == "PASS" for r in rows) else 1


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--duration-s", type=float, default=600.0, help="session length (the drive is ~10 min)")
    ap.add_argument("--seed", type=int, default=1, help="simulated drive and RTCM seed")
    ap.add_argument("--inner", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    return inner(args) if args.inner else outer(args)


if __name__ == "__main__":
    sys.exit(main())
