"""``rtkdr live``: real-time fusion on the car (a thin layer over :class:`rtkdr.live.LiveLoop`)."""

from __future__ import annotations

import signal
import threading
import time
import tomllib
from pathlib import Path

import typer

from rich.markup import escape

from rtkdr.cli.common import FusionOption, ParamsOption, SetOption, console, err_console, load_params, user_errors, with_fusion

STATUS_EVERY_S = 1.0
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


def _positive(value: float) -> float:
    """A time or rate that must be > 0 (typer's min= cannot leave 0 out)."""
    if not value > 0:
        raise typer.BadParameter(f"{value:g} is not in the range x>0.")
    return value


def _session_params(vehicle: dict, base, overrides: dict, source: Path | None):
    """Parameters as ``rtkdr run`` forms them: defaults, drive.toml ``[vehicle]``, the --params file, --set."""
    from rtkdr.core import Params
    from rtkdr.io.drive import LATENCY_KEYS, VEHICLE_KEYS
    from rtkdr.io.errors import DriveFormatError

    implied = {}
    for k, v in vehicle.items():
        if k not in VEHICLE_KEYS + LATENCY_KEYS:
            continue  # other [vehicle] keys are for the readers, as in rtkdr run
        try:
            implied[f"{'vehicle' if k in VEHICLE_KEYS else 'dr'}.{k}"] = float(v)
        except (TypeError, ValueError):
            raise DriveFormatError(source or "--drive-config", f"[vehicle] {k} = {v!r}: expected a number") from None
    p = Params().with_overrides(implied, source=f"{source} [vehicle]")
    if base is not None:
        # the user's parameter file wins for every key it sets differently from the defaults (as in rtkdr run)
        default_rows = {k: v for k, v, _, _ in Params().rows()}
        p = p.with_overrides({k: v for k, v, _, _ in base.rows() if default_rows[k] != v}, source="parameters")
    return p.with_overrides(overrides) if overrides else p


def _origin(text: str | None) -> tuple[float, float] | None:
    if text is None:
        return None
    lat, sep, lon = text.partition(",")
    try:
        origin = (float(lat), float(lon))
    except ValueError:
        raise typer.BadParameter(f"--origin {text!r}: expected LAT,LON in degrees, e.g. 37.7210,-122.4723") from None
    if not sep or not (abs(origin[0]) <= 90 and abs(origin[1]) <= 180):
        raise typer.BadParameter(f"--origin {text!r}: expected LAT,LON in degrees, e.g. 37.7210,-122.4723")
    return origin


def _say_errors(st, said: dict[str, str]) -> None:
    """Print each source's error once when it appears or changes (the retries go on quietly)."""
    from rtkdr.live.status import SourceState

    items = [("gnss", st.gnss.url, st.gnss.state, st.gnss.last_error), ("can", st.can.url, st.can.state, st.can.last_error),
             ("ntrip", st.corrections.url, st.corrections.state, st.corrections.last_error)]
    items += [(name, "", SourceState.RECONNECTING, err) for name, err in st.output_errors.items()]
    for name, url, state, err in items:
        if state == SourceState.CONNECTED or not err:
            said.pop(name, None)  # recovered: a new failure is said again
            continue
        if said.get(name) != err:
            said[name] = err
            where = f" {url}" if url else ""
            then = "" if state == SourceState.ENDED else " (retrying with backoff)"  # ntrip: stopped after its refusals
            err_console.print(f"[yellow]{name}{escape(where)}:[/] {escape(err)}{then}", highlight=False, soft_wrap=True)


def register(app: typer.Typer) -> None:
    @app.command()
    @user_errors
    def live(
        gnss: str = typer.Option(None, "--gnss", help="receiver: serial:///dev/ttyACM0?baud=115200 | tcp://HOST:PORT | file://log.nmea (NMEA/UBX; &proto=nmea|ubx)"),
        can_url: str = typer.Option(None, "--can", help="vehicle bus: socketcan:can0?bitrate=500000 | virtual:NAME | INTERFACE:CHANNEL?OPTION=VALUE (python-can Bus keywords) | file://can.log"),
        dbc: Path = typer.Option(None, "--dbc", help="vehicle DBC (overrides the [can] dbc of --drive-config)"),
        drive_config: Path = typer.Option(None, "--drive-config", help="drive.toml with the [can] map (which DBC signal is which input)"),
        calib: Path = typer.Option(None, "--calib", help="start from this calibration (rtkdr.io.calib JSON)"),
        save_calib: Path = typer.Option(None, "--save-calib", help="write the calibration learned in this session on exit"),
        ntrip: str = typer.Option(None, "--ntrip", help="RTK corrections: ntrip://USER@CASTER:2101/MOUNT or ntrips:// (TLS; ?ca=PEM) (RTCM3 written to the --gnss port; ?gga=S, ?version=1|2); the password from --ntrip-password-file, $RTKDR_NTRIP_PASSWORD or ~/.netrc (or USER:PASS@, visible in ps)"),
        ntrip_password_file: Path = typer.Option(None, "--ntrip-password-file", help="the NTRIP password: the first line of this file (keeps it out of ps and the unit file)"),
        gga_every_s: float = typer.Option(10.0, "--gga-every-s", min=0, help="send the position to the caster every S seconds (VRS); 0 = never"),
        corrections_max_age_s: float = typer.Option(10.0, "--corrections-max-age-s", callback=_positive, help="corrections older than this are reported stale"),
        foxglove: str = typer.Option(None, "--foxglove", help="live map: serve the pose, fixes and status on ws://127.0.0.1:8765 (Foxglove WebSocket)"),
        nmea_out: str = typer.Option(None, "--nmea-out", help="serve NMEA GGA/RMC/GST on tcp://HOST:PORT"),
        gpsd_control: Path = typer.Option(None, "--gpsd-control", help="gpsd's control socket (gpsd -F PATH; Debian: /run/gpsd.sock): tell gpsd to read --nmea-out at start and whenever it lost it"),
        can_out: str = typer.Option(None, "--can-out", help="send RTKDR_* frames (rtkdr_output.dbc) on INTERFACE:CHANNEL?OPTION=VALUE (retried until the bus is up)"),
        record: Path = typer.Option(None, "--record", help="record the session as a drive folder (rtkdr run DIR replays it); strftime codes allowed: drives/%Y%m%d-%H%M%S"),
        origin: str = typer.Option(None, "--origin", help="LAT,LON centre of the plane (default: the first fix)"),
        speed: float = typer.Option(1.0, "--speed", help="file:// sources: 1 = real time, N = N x faster, 0 = as fast as possible"),
        silence_s: float = typer.Option(0.5, "--silence-s", callback=_positive, help="a source quiet this long is reported silent"),
        flood_fps: float = typer.Option(5000.0, "--flood-fps", callback=_positive, help="CAN frame rate reported as a flood"),
        nmea_every: int = typer.Option(1, "--nmea-every", min=1, help="NMEA every N steps (1 = at the wheel-speed rate)"),
        duration_s: float = typer.Option(0.0, "--duration-s", min=0, help="stop after this long (0 = until Ctrl-C or the files end)"),
        quiet: bool = typer.Option(False, "--quiet", "-q", help="no status line every second"),
        # --- issue 28 part A (helper A): host clock, output cap, duplicate frames
        host_clock: str = typer.Option("correct", "--host-clock", help="a host clock off the receiver's UTC: correct (fix times moved onto the bus clock, said once) or flag (outputs marked untrusted)"),
        max_output_hz: float = typer.Option(200.0, "--max-output-hz", min=0, help="publish at most this many outputs per second (0 = no cap; the record keeps every step)"),
        duplicate_window_s: float = typer.Option(0.002, "--duplicate-window-s", min=0, help="a CAN frame with the id and data of one this close before it (or half its id's period) is a copy, dropped while copies are the pattern (a bridged bus); 0 = keep all"),
        # --- end part A
        params: Path = ParamsOption,
        set_: list[str] = SetOption,
        fusion: str = FusionOption,
    ) -> None:
        """Fuse a live receiver and vehicle bus in real time; publish on CAN and NMEA/TCP; Ctrl-C stops (the record is flushed)."""
        from rtkdr.core import Params
        from rtkdr.io.calib import load_calibration, save_calibration
        from rtkdr.io.errors import DriveFormatError
        from rtkdr.io.readers.canmap import parse_can_map
        from rtkdr.live import LiveConfig, LiveLoop
        from rtkdr.live.ntrip import NtripUrlError
        from rtkdr.live.sources import SourceState, SourceUrlError

        if gnss is None and can_url is None:
            raise typer.BadParameter("give at least --gnss or --can")
        if host_clock not in ("correct", "flag"):
            raise typer.BadParameter(f"--host-clock {host_clock!r}: expected correct or flag")
        if gpsd_control is not None and nmea_out is None:
            raise typer.BadParameter("--gpsd-control needs --nmea-out (the NMEA server gpsd reads)")
        if record is not None and "%" in str(record):
            record = Path(time.strftime(str(record)))  # one folder per start (a service restarts with the same command)
        if record is not None:
            from rtkdr.io.outputs import OutputPathError, output_folder

            if record.is_dir() and any(record.iterdir()):
                # a record is never overwritten: its tables are truncated at the start, and a session is gone
                raise OutputPathError(f"--record {record}: the folder is not empty (a previous record?); give a new one, "
                                      "e.g. with strftime codes: --record drives/%Y%m%d-%H%M%S")
            output_folder(record, "record folder")
        if save_calib is not None:
            from rtkdr.io.outputs import output_file

            output_file(save_calib, "calibration file")  # writable now, not found out at the end of the session
        base, overrides = load_params(params, with_fusion(set_, fusion))
        can_map = None
        table: dict = {}
        if drive_config is not None:
            try:
                table = tomllib.loads(drive_config.read_text())
            except OSError as exc:
                raise DriveFormatError(drive_config, f"cannot read: {exc.strerror}") from exc
            except tomllib.TOMLDecodeError as exc:
                raise DriveFormatError(drive_config, f"not valid TOML: {exc}") from exc
            if "can" in table:
                can_table = dict(table["can"])
                if dbc is not None:
                    can_table["dbc"] = str(dbc.resolve())
                can_map = parse_can_map(can_table, drive_config.parent, source=drive_config)
        vehicle = dict(table.get("vehicle", {}))
        p = _session_params(vehicle, base, overrides, drive_config)
        if can_url is not None and can_map is None:
            raise DriveFormatError(drive_config or "--drive-config", "--can needs the [can] map: --drive-config drive.toml with a [can] table (and --dbc)")
        cal = load_calibration(calib) if calib is not None else None
        if ntrip is not None:  # --- ntrip (issue 28.3): the password sources are read here, the URL is passed parsed
            from rtkdr.live.ntrip import parse_ntrip_url

            try:
                ntrip = parse_ntrip_url(ntrip, password_file=ntrip_password_file)
            except NtripUrlError as exc:
                raise DriveFormatError("rtkdr live", str(exc)) from None
        elif ntrip_password_file is not None:
            raise typer.BadParameter("--ntrip-password-file needs --ntrip")
        cfg = LiveConfig(
            gnss_url=gnss, can_url=can_url, can_map=can_map, params=p, calibration=cal, calib_file=calib,
            origin_deg=_origin(origin), can_out=can_out, nmea_out=nmea_out, record_dir=record, speed=speed,
            silence_timeout_s=silence_s, flood_fps=flood_fps, nmea_every=nmea_every, vehicle=vehicle or None,
            ntrip_url=ntrip, foxglove_url=foxglove, gga_every_s=gga_every_s, corrections_max_age_s=corrections_max_age_s,
            host_clock_correct=host_clock == "correct", max_output_hz=max_output_hz, duplicate_window_s=duplicate_window_s,
        )
        try:
            loop = LiveLoop(cfg)
            loop.start()
        except (SourceUrlError, NtripUrlError, ValueError, OverflowError, OSError) as exc:  # (Overflow: a port > 65535)
            raise DriveFormatError("rtkdr live", str(exc)) from exc
        if loop.nmea is not None:
            console.print(f"NMEA on tcp://{loop.nmea.address[0]}:{loop.nmea.port}")
        gpsd_ctl = None
        if gpsd_control is not None:  # --- gpsd (issue 28.4): once rtkdr listens, and again whenever gpsd lost it
            from rtkdr.live.gpsd_control import GpsdAnnouncer, device_url

            nmea_srv = loop.nmea
            gpsd_ctl = GpsdAnnouncer(gpsd_control, device_url(nmea_srv.address[0], nmea_srv.port), accepted=lambda: nmea_srv.accepted)
            answer = gpsd_ctl.announce()
            if answer:  # OK: added; ERROR: gpsd had it (from before a restart) and reopens it now
                console.print(f"gpsd {gpsd_control}: reading {gpsd_ctl.device}" + ("" if answer == "OK" else " (gpsd knew it: reopening)"))
            else:
                err_console.print(f"[yellow]gpsd:[/] {escape(gpsd_ctl.last_error)} (retrying every {gpsd_ctl.every_s:g} s)",
                                  highlight=False, soft_wrap=True)
            gpsd_ctl.start()
        for sink in loop.extra_outputs:
            if sink.name == "foxglove":
                console.print(f"Foxglove WebSocket on ws://{sink.host}:{sink.port}")

        stop = threading.Event()
        # Ctrl-C, and SIGTERM (what systemd and docker send): stop cleanly, flush the record, save the calibration
        previous = {sig: signal.signal(sig, lambda *_: stop.set()) for sig in STOP_SIGNALS}
        said: dict[str, str] = {}
        try:
            waited = 0.0
            while not stop.wait(STATUS_EVERY_S):
                waited += STATUS_EVERY_S
                st = loop.status()
                _say_errors(st, said)
                while loop.messages:  # part A: the host clock's verdict, said once
                    err_console.print(f"[yellow]{escape(loop.messages.popleft())}[/]", highlight=False, soft_wrap=True)
                if not quiet:
                    err_console.print(st.summary(), highlight=False)
                sources = [s for s in (st.gnss, st.can) if s.state != SourceState.NOT_CONFIGURED]
                if sources and all(s.state == SourceState.ENDED for s in sources) and st.queue_len == 0:
                    break  # every source was a file and all have ended
                if duration_s and waited >= duration_s:
                    break
                if st.error:
                    break
        finally:
            for sig, handler in previous.items():
                signal.signal(sig, handler)
            if gpsd_ctl is not None:
                gpsd_ctl.stop()
            final = loop.stop()
        console.print(final.summary())
        while loop.messages:  # part A: anything not said yet
            err_console.print(f"[yellow]{escape(loop.messages.popleft())}[/]", highlight=False, soft_wrap=True)
        if final.drops:
            console.print("dropped: " + ", ".join(f"{k} {v}" for k, v in sorted(final.drops.items())))
        if final.events:
            console.print("events: " + ", ".join(f"{k} {v}" for k, v in sorted(final.events.items())))
        if final.engine_rejections:
            console.print("estimator: " + ", ".join(f"{k} {v}" for k, v in sorted(final.engine_rejections.items(), key=lambda kv: -kv[1])))
        if record is not None:
            console.print(f"[green]recorded[/] {record} ({loop.steps} steps)")
        if save_calib is not None:
            from rtkdr.io.outputs import atomic_output

            # part A: a value of the file is not replaced by a less certain one without evidence (rtkdr.io.calib)
            from rtkdr.io.calib import CalibrationFileError, choose_saved, load_calibration_std

            old, note = None, ""
            if save_calib.is_file():
                try:
                    old = (load_calibration(save_calib), load_calibration_std(save_calib))
                except CalibrationFileError as exc:
                    note = f" (replaced: {exc})"
            cal_out, std_out, notes = choose_saved(old, (loop.calibration(), loop.calibration_std()))
            with atomic_output(save_calib, "calibration file") as partial:
                save_calibration(cal_out, partial, drive=str(record or "live"), std=std_out)
            console.print(f"[green]wrote[/] {save_calib}{escape(note)}: " + escape("; ".join(notes)))
        if final.error:
            err_console.print(f"[bold red]error:[/] the estimator stopped: {final.error}")
            raise typer.Exit(1)
