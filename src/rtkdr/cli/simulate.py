"""``rtkdr simulate``: write a simulated drive folder with ground truth."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.console import Console
from rich.markup import escape

# The simulator (numpy, pyproj) is imported when the command runs, not when the CLI starts; the two
# defaults are spelled here for the help text (tests/test_startup.py checks them against rtkdr.sim.profiles).
DEFAULT_GNSS_PROFILE = "rtk-10hz"
DEFAULT_VEHICLE_PROFILE = "can-50hz"


def parse_sets(items: list[str]) -> dict[str, object]:
    """``["gnss.rate_hz=5", ...]`` -> ``{"gnss.rate_hz": 5}`` (values are TOML literals)."""
    from rtkdr.sim import parse_value

    out: dict[str, object] = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise typer.BadParameter(f"expected key=value, got {item!r}", param_hint="--set")
        out[key.strip()] = parse_value(value.strip())
    return out


def register(app: typer.Typer) -> None:
    """Add the ``simulate`` command to ``app``."""

    from rtkdr.cli.common import user_errors

    @app.command("simulate")
    @user_errors
    def simulate_cmd(
        scenario: str = typer.Argument(None, help="Preset name (see --list), or 'suite' for all of them."),
        out: Path = typer.Option(None, "-o", "--out", help="Drive folder to write (suite: one subfolder per preset)."),
        seed: int = typer.Option(0, "--seed", min=0, help="Random seed (0 or more): same seed, same files."),
        sets: list[str] = typer.Option([], "--set", help="Override a parameter: --set gnss.rate_hz=5 (TOML literal values)."),
        gnss_name: str = typer.Option(DEFAULT_GNSS_PROFILE, "--gnss-profile",
                                      help="GNSS receiver profile (see --list); NAME@0.5hz for another rate, NAME+nostd for no std columns."),
        vehicle_name: str = typer.Option(DEFAULT_VEHICLE_PROFILE, "--vehicle-profile", help="Vehicle sensor profile (see --list)."),
        list_: bool = typer.Option(False, "--list", help="List the presets and the profiles, and exit."),
        faults: list[str] = typer.Option([], "--fault", help="Inject a fault: NAME[@t0:t1][,key=value] (s from the start; docs/faults.md)."),
    ) -> None:
        """Simulate a drive (GNSS, wheels, yaw rate, IMU) with its ground truth and lane map."""
        from rtkdr.sim import ParamError, list_scenarios, simulate, write_drive
        from rtkdr.sim.profiles import GNSS_PROFILES, VEHICLE_PROFILES, gnss_profile, vehicle_profile
        from rtkdr.sim.scenarios import PRESETS, SUITE

        console = Console()
        if list_:
            console.print("[bold]presets[/bold]", highlight=False)
            for name, description in list_scenarios().items():
                console.print(f"  [bold]{name:16s}[/bold] {escape(description)}", highlight=False, soft_wrap=True)
            console.print("[bold]GNSS profiles[/bold] (--gnss-profile; NAME@0.5hz, NAME+nostd)", highlight=False)
            for name, gp in GNSS_PROFILES.items():
                default = " (default)" if name == DEFAULT_GNSS_PROFILE else ""
                console.print(f"  [bold]{name:16s}[/bold] {escape(gp.description)}{default}", highlight=False, soft_wrap=True)
            console.print("[bold]vehicle profiles[/bold] (--vehicle-profile)", highlight=False)
            for name, vp in VEHICLE_PROFILES.items():
                default = " (default)" if name == DEFAULT_VEHICLE_PROFILE else ""
                console.print(f"  [bold]{name:16s}[/bold] {escape(vp.description)}{default}", highlight=False, soft_wrap=True)
            return
        if scenario is None:
            raise typer.BadParameter("give a SCENARIO (or --list)", param_hint="SCENARIO")
        if out is None:
            raise typer.BadParameter("give the drive folder to write with -o DRIVE", param_hint="-o")
        if scenario != SUITE and scenario not in PRESETS:
            raise typer.BadParameter(f"unknown scenario {scenario!r}; known: {', '.join(list_scenarios())}", param_hint="SCENARIO")
        try:
            gnss_profile(gnss_name)
        except ParamError as exc:
            raise typer.BadParameter(str(exc), param_hint="--gnss-profile") from exc
        try:
            vehicle_profile(vehicle_name)
        except ParamError as exc:
            raise typer.BadParameter(str(exc), param_hint="--vehicle-profile") from exc
        overrides = parse_sets(sets)
        from rtkdr.io.outputs import atomic_folder, output_folder

        output_folder(out, "simulated drive folder")  # writable, before the simulation
        profiles = {"gnss_profile": gnss_name, "vehicle_profile": vehicle_name}
        names = list(PRESETS) if scenario == SUITE else [scenario]
        try:
            with atomic_folder(out, "simulated drive folder"):  # a failure leaves no half-written folder behind (io/outputs.py)
                if scenario == SUITE:
                    from rich.progress import Progress

                    with Progress(console=console, transient=True) as progress:
                        task = progress.add_task("simulating", total=len(names))
                        for name in names:
                            progress.update(task, description=f"simulating {name}")
                            sim = simulate(name, seed, overrides, **profiles)
                            write_drive(sim, out / name)
                            progress.advance(task)
                    for name in names:
                        console.print(f"wrote {out / name}", highlight=False)
                else:
                    sim = simulate(scenario, seed, overrides, **profiles)
                    write_drive(sim, out)
                    console.print(f"wrote {out}: {sim.scenario}, seed {seed}, {sim.duration_s / 60.0:.1f} min, "
                                  f"GNSS {sim.gnss_profile.name}, vehicle {sim.vehicle_profile.name}", highlight=False)
                    if faults:
                        from rtkdr.faults import apply_faults, parse_fault, write_fault_tables
                        from rtkdr.io.drive import load_drive

                        try:
                            parsed = [parse_fault(f, sim.duration_s) for f in faults]
                        except ValueError as exc:
                            raise typer.BadParameter(str(exc), param_hint="--fault") from exc
                        faulted = apply_faults(load_drive(out), parsed, seed)
                        write_fault_tables(faulted, out)
                        console.print(f"faults: {', '.join(faults)} (segments fault:<name>)", highlight=False)
        except ParamError as exc:
            raise typer.BadParameter(str(exc), param_hint="--set") from exc
