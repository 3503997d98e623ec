"""``gridresponder dnp3 ...``: serve DNP3 outstations on loopback and poll them.

``dnp3 outstation --case NAME`` serves the outstations of a :class:`~gridresponder.plant.Plant`
(the case's SCADA spec, :class:`~gridresponder.cases.scada.ScadaSpec`: one outstation per
controllable device plus one bus/substation RTU per substation, which also serves its
branches' flows and breakers) at one hour of a day and scenario: a command an outstation
decodes goes to the plant, which applies it (capacitor, tap, battery set-point, breaker), re-solves
the grid and refreshes every database, so the next poll reads the new operating point. Values
are the solved ones unless ``--noise`` (the plant's measurement noise and deadbands); the
scenario's cyber events (DoS, injections) are not played against the TCP server.
``--demo`` / ``--devices-json`` serve plain outstations (commands only echo into their
databases).

``dnp3 poll`` is a real master: an integrity poll, then optional DIRECT_OPERATE commands named
by point (``setpoint_mw=20``, ``status=1``, ``Line 4-5.closed=0``; the point map comes from
``--case``, built from the same SCADA spec, or from ``--map-json``) or by index (``ao:0=20``,
``crob:0=1``). With ``--json`` a reading that is not finite (NaN: the served grid diverged)
is printed as ``null``, so the line stays valid JSON.
"""

from __future__ import annotations

import asyncio
import json
import math
import signal
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from gridresponder.cli import checks
from gridresponder.errors import InputError

if TYPE_CHECKING:
    from gridresponder.cyber.outstation import Outstation
    from gridresponder.cyber.points import OutstationMap, PointMap
    from gridresponder.plant import Plant


def register(app: typer.Typer) -> None:
    """Attach the ``dnp3`` sub-app (``outstation`` and ``poll``) to ``app``."""
    sub = typer.Typer(
        help="DNP3 outstations and master over TCP on 127.0.0.1.", no_args_is_help=True
    )

    @sub.command("outstation")
    def outstation(
        case: Annotated[
            str | None, typer.Option(help="Serve this case's outstations (the plant).")
        ] = None,
        scenario: Annotated[str, typer.Option(help="Scenario of the served day.")] = "normal",
        day: Annotated[
            int | None, typer.Option(help="Day of the year, 0-363 (default: a winter weekday).")
        ] = None,
        hour: Annotated[int, typer.Option(help="Hour of the day, 0-23.")] = 12,
        seed: Annotated[
            int, typer.Option(help="Seed of the day's per-load variation and of the noise.")
        ] = 0,
        noise: Annotated[
            bool,
            typer.Option(
                "--noise", help="Report with the plant's measurement noise and deadbands."
            ),
        ] = False,
        devices_json: Annotated[
            Path | None, typer.Option(help="JSON list of [name, kind, outstation].")
        ] = None,
        demo: Annotated[
            bool, typer.Option("--demo", help="Use the wscc9 demo device list.")
        ] = False,
        port: Annotated[
            int, typer.Option(help="TCP port on 127.0.0.1 (0: any free port).")
        ] = 20000,
    ) -> None:
        """Serve outstations until stopped; prints ONE JSON line (port, addresses, points)."""
        from gridresponder.cyber.outstation import Outstation

        if day is not None:
            checks.day("--day", day)
        checks.hour("--hour", hour)
        checks.seed("--seed", seed)
        checks.port("--port", port, allow_zero=True)
        if devices_json is not None:
            checks.input_file("--devices-json", devices_json)
        if sum((case is not None, devices_json is not None, demo)) != 1:
            raise InputError("give exactly one of --case NAME, --devices-json FILE or --demo")
        info: dict[str, object] = {"host": "127.0.0.1", "master_address": 1}
        stations: Sequence[Outstation]
        if case is not None:
            plant = serving_plant(case, scenario, day=day, hour=hour, seed=seed, noise=noise)
            stations = plant.outstations
            info |= {
                "case": plant.case.name,
                "scenario": scenario,
                "day": plant.day,
                "hour": plant.hour,
                "seed": seed,
                "noise": noise,
            }
        else:
            stations = [Outstation(m) for m in _device_map(devices_json).outstations]
        asyncio.run(_serve(stations, port, info))

    @sub.command("poll")
    def poll(
        address: Annotated[int, typer.Option(help="Outstation DNP3 address.")],
        port: Annotated[int, typer.Option(help="TCP port on 127.0.0.1.")] = 20000,
        operate: Annotated[
            list[str] | None,
            typer.Option(
                help="Command POINT=VALUE (a point name of the map, e.g. setpoint_mw=20 or "
                "status=1) or TYPE:INDEX=VALUE with TYPE ao (g41v3) or crob (g12v1)."
            ),
        ] = None,
        case: Annotated[
            str | None, typer.Option(help="Point names from this case's device map.")
        ] = None,
        map_json: Annotated[
            Path | None, typer.Option(help="Point names from the server's printed JSON line.")
        ] = None,
        timeout_s: Annotated[float, typer.Option(help="Response timeout, s.")] = 2.0,
        as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object.")] = False,
    ) -> None:
        """A real integrity poll (and optional commands); prints decoded points and RTT."""
        checks.dnp3_address("--address", address)
        checks.port("--port", port)
        checks.seconds("--timeout-s", timeout_s, positive=True)
        if map_json is not None:
            checks.input_file("--map-json", map_json)
        for spec in operate or []:
            _operate_value(spec)
        omap = remote_map(address, case, map_json)
        result = asyncio.run(poll_outstation(port, address, operate or [], timeout_s, omap))
        if as_json:
            print(json.dumps(_json_safe(result), allow_nan=False))
        else:
            for k, v in result.items():
                print(f"{k}: {v}")

    app.add_typer(sub, name="dnp3")


def serving_plant(
    case: str,
    scenario: str = "normal",
    *,
    day: int | None = None,
    hour: int = 12,
    seed: int = 0,
    noise: bool = False,
) -> Plant:
    """The plant ``dnp3 outstation --case`` serves, with ``hour`` begun.

    Args:
        case: case name or spec file.
        scenario: scenario name or file (its physical events shape the hour).
        day: day of the year, 0–363 (default: a typical winter weekday).
        hour: the hour begun, 0–23 (batteries at their initial state of charge).
        seed: the plant's seed (the day's per-load variation, network and noise).
        noise: report with the plant's default measurement noise and deadbands (else exact).

    Raises:
        InputError: unknown case or scenario, a day or hour out of range.
    """
    from gridresponder.cases import load_case
    from gridresponder.cases.profiles import typical_winter_weekday
    from gridresponder.cases.scenarios import get_scenario
    from gridresponder.plant import MeasurementNoise, Plant

    d = typical_winter_weekday() if day is None else day
    if not 0 <= d <= 363:
        raise InputError(f"--day must be in 0..363, got {d}")
    if not 0 <= hour <= 23:
        raise InputError(f"--hour must be in 0..23, got {hour}")
    c = load_case(case)
    plant = Plant(
        c,
        get_scenario(c.name, scenario),
        day=d,
        seed=seed,
        noise=MeasurementNoise() if noise else MeasurementNoise.off(),
    )
    plant.begin_hour(hour)
    return plant


def _json_safe(obj: object) -> object:
    """``obj`` with every non-finite float (a diverged grid's NaN readings) as None (null)."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _json_safe(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_json_safe(v) for v in obj]
    return obj


def _device_map(devices_json: Path | None) -> PointMap:
    from gridresponder.cyber.points import WSCC9_DEMO_DEVICES, build_point_map

    if devices_json is None:
        return build_point_map([list(d) for d in WSCC9_DEMO_DEVICES])
    try:
        devices = json.loads(devices_json.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise InputError(f"cannot read devices JSON {devices_json}: {exc}") from exc
    if not isinstance(devices, list):
        raise InputError("devices JSON must be a list of [name, kind, outstation]")
    return build_point_map(devices)


async def _serve(stations: Sequence[Outstation], port: int, info: dict[str, object]) -> None:
    """Serve ``stations`` on one port until SIGINT / SIGTERM; print the JSON line first."""
    from gridresponder.cyber.live import OutstationServer

    server = OutstationServer(stations, port=port)
    try:
        await server.start()
    except OSError as exc:
        raise InputError(f"cannot listen on 127.0.0.1:{port}: {exc}") from exc
    maps = [o.map.to_json() for o in stations]
    info = {**info, "port": server.port, "outstations": maps}
    print(json.dumps(info), flush=True)
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, stop.set)
    try:
        await stop.wait()
    finally:
        await server.stop()


def remote_map(address: int, case: str | None, map_json: Path | None) -> OutstationMap | None:
    """The point map of the outstation at ``address``, or None when neither source is given.

    From ``case``: the case's SCADA spec (:class:`~gridresponder.cases.scada.ScadaSpec`, the
    plant's own layout, branch points of the bus RTUs included); from ``map_json``: the JSON
    line a ``dnp3 outstation`` server printed.

    Raises:
        InputError: both sources, an unknown case, no outstation at ``address`` or an
            unreadable map file.
    """
    from gridresponder.cyber.points import (
        DeviceSpec,
        OutstationMap,
        PointDef,
        as_specs,
        build_point_map,
    )

    if case is not None and map_json is not None:
        raise InputError("give at most one of --case and --map-json")
    if case is not None:
        from gridresponder.cases import load_case
        from gridresponder.cases.scada import ScadaSpec

        for om in build_point_map(ScadaSpec.of(load_case(case)).device_rows()).outstations:
            if om.address == address:
                return om
        raise InputError(f"case {case} has no outstation at DNP3 address {address}")
    if map_json is None:
        return None
    try:
        text = map_json.read_text().strip().splitlines()
        info = json.loads(text[0] if text else "")
        for o in info["outstations"]:
            if int(o["address"]) != address:
                continue
            devs = as_specs([(str(n), str(k), str(o["name"])) for n, k in o["devices"]])
            pts = {
                t: tuple(PointDef(str(d), str(p), t, int(i)) for i, d, p in o["points"][t])
                for t in ("ai", "bi", "ao", "crob")
            }
            return OutstationMap(
                str(o["name"]),
                address,
                tuple(DeviceSpec(d.name, d.kind, d.outstation) for d in devs),
                pts["ai"],
                pts["bi"],
                pts["ao"],
                pts["crob"],  # type: ignore[arg-type]
            )
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise InputError(f"cannot read the point map {map_json}: {exc}") from exc
    raise InputError(f"{map_json} lists no outstation at DNP3 address {address}")


def _operate_value(spec: str) -> float:
    """The value of one ``--operate POINT=VALUE``: a number a float32 analog output can carry.

    Raises:
        InputError: no ``=``, no point, a value that is not a number or does not fit a float32.
    """
    lhs, sep, rhs = spec.partition("=")
    try:
        value = float(rhs)
    except ValueError:
        sep = ""
    if not sep or not lhs:
        raise InputError(f"bad --operate {spec!r}; expected POINT=VALUE or ao:INDEX=VALUE")
    return checks.float32(f"--operate {spec!r}:", value)


def _parse_operate(spec: str, omap: OutstationMap | None) -> tuple[str, int, float, str | None]:
    """``(type, index, value, device)`` of one ``--operate`` argument."""
    value = _operate_value(spec)
    lhs = spec.partition("=")[0]
    typ, colon, idx = lhs.partition(":")
    if colon:
        if typ not in ("ao", "crob") or not idx.isdigit() or int(idx) > 65535:
            raise InputError(f"bad --operate {spec!r}; expected ao:INDEX=VALUE or crob:INDEX=0|1")
        if typ == "crob" and value not in (0.0, 1.0):
            raise InputError(f"bad --operate {spec!r}; a crob value is 0 (off) or 1 (on)")
        return typ, int(idx), value, None
    if omap is None:
        raise InputError(f"--operate {lhs}=...: naming a point needs --case or --map-json")
    hits = [p for p in (*omap.ao, *omap.crob) if p.point == lhs or f"{p.device}.{p.point}" == lhs]
    if len(hits) != 1:
        names = sorted({f"{p.device}.{p.point}" for p in (*omap.ao, *omap.crob)})
        why = "is ambiguous" if hits else "is not a command point"
        raise InputError(f"--operate {lhs!r} {why} of {omap.name}; known: {', '.join(names)}")
    if hits[0].type == "crob" and value not in (0.0, 1.0):
        raise InputError(f"bad --operate {spec!r}; {lhs} is a crob: 0 (off) or 1 (on)")
    return hits[0].type, hits[0].index, value, hits[0].device


async def poll_outstation(
    port: int, address: int, operate: list[str], timeout_s: float, omap: OutstationMap | None
) -> dict[str, object]:
    """One integrity poll of the outstation at ``address``, then each ``--operate`` command.

    Args:
        port: TCP port on 127.0.0.1.
        address: the outstation's DNP3 address.
        operate: ``POINT=VALUE`` / ``DEVICE.POINT=VALUE`` (needs ``omap``) or
            ``ao:INDEX=VALUE`` / ``crob:INDEX=0|1``, sent one DIRECT_OPERATE each.
        timeout_s: response timeout, s.
        omap: the outstation's point map (decodes points by name), or None.

    Returns:
        The JSON object ``dnp3 poll --json`` prints (``points`` only with ``omap``).

    Raises:
        InputError: a bad ``--operate`` or no outstation listening on ``port``.
    """
    from gridresponder.cyber.dnp3.objects import (
        OP_LATCH_OFF,
        OP_LATCH_ON,
        AnalogInput,
        AnalogOutput,
        BinaryInput,
        Crob,
        prefixed_block,
    )
    from gridresponder.cyber.live import LiveMaster
    from gridresponder.cyber.master import MasterConfig
    from gridresponder.cyber.points import OutstationMap

    cmds = [_parse_operate(s, omap) for s in operate]
    target = omap or OutstationMap("remote", address, (), (), (), (), ())
    master = LiveMaster(target, port, MasterConfig(response_timeout_s=timeout_s))
    try:
        await master.connect(reset_link=True)
    except (OSError, TimeoutError) as exc:
        raise InputError(f"cannot reach a DNP3 outstation at 127.0.0.1:{port}: {exc}") from exc
    try:
        res = await master.transact(master.session.integrity_poll())
        out: dict[str, object] = {"port": port, "address": address, "rtt_ms": res.rtt_ms}
        out["outstation"] = omap.name if omap is not None else None
        out["timed_out"] = res.timed_out
        if res.apdu is not None:
            out["iin"] = [res.apdu.iin1, res.apdu.iin2]
            ai, bi = {}, {}
            for blk in res.apdu.objects:
                for p in blk.points:
                    if isinstance(p, AnalogInput):
                        ai[str(p.index)] = p.value
                    elif isinstance(p, BinaryInput):
                        bi[str(p.index)] = p.value
            out["analog_inputs"], out["binary_inputs"] = ai, bi
            if omap is not None:
                out["points"] = master.session.measurements(res.apdu)
        results = []
        for typ, idx, val, device in cmds:
            if typ == "ao":
                blk = prefixed_block(41, 3, (AnalogOutput(idx, val),))
            else:
                blk = prefixed_block(
                    12, 1, (Crob(idx, OP_LATCH_ON if val >= 0.5 else OP_LATCH_OFF),)
                )
            r = await master.transact(master.session.direct_operate((blk,)))
            status = None
            if r.apdu is not None and r.apdu.objects and r.apdu.objects[0].points:
                status = getattr(r.apdu.objects[0].points[0], "status", None)
            results.append(
                {
                    "point": f"{typ}:{idx}",
                    "device": device,
                    "value": val,
                    "status": status,
                    "rtt_ms": r.rtt_ms,
                    "timed_out": r.timed_out,
                }
            )
        if results:
            out["commands"] = results
        return out
    finally:
        await master.close()
