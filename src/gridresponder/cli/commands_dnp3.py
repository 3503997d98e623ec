"""``gridresponder dnp3 ...``: serve DNP3 outstations on loopback and poll them."""

from __future__ import annotations

import asyncio
import json
import signal
from pathlib import Path
from typing import Annotated

import typer

from gridresponder.errors import InputError


def register(app: typer.Typer) -> None:
    """Attach the ``dnp3`` sub-app (``outstation`` and ``poll``) to ``app``."""
    sub = typer.Typer(
        help="DNP3 outstations and master over TCP on 127.0.0.1.", no_args_is_help=True
    )

    @sub.command("outstation")
    def outstation(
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
        from gridresponder.cyber.live import OutstationServer
        from gridresponder.cyber.outstation import Outstation
        from gridresponder.cyber.points import WSCC9_DEMO_DEVICES, build_point_map

        if (devices_json is None) == (not demo):
            raise InputError("give exactly one of --devices-json FILE or --demo")
        if devices_json is not None:
            try:
                devices = json.loads(devices_json.read_text())
            except (OSError, json.JSONDecodeError) as exc:
                raise InputError(f"cannot read devices JSON {devices_json}: {exc}") from exc
            if not isinstance(devices, list):
                raise InputError("devices JSON must be a list of [name, kind, outstation]")
        else:
            devices = [list(d) for d in WSCC9_DEMO_DEVICES]
        pmap = build_point_map(devices)

        async def serve() -> None:
            server = OutstationServer([Outstation(m) for m in pmap.outstations], port=port)
            try:
                await server.start()
            except OSError as exc:
                raise InputError(f"cannot listen on 127.0.0.1:{port}: {exc}") from exc
            info = {"host": "127.0.0.1", "port": server.port, "master_address": 1}
            info["outstations"] = [m.to_json() for m in pmap.outstations]
            print(json.dumps(info), flush=True)
            stop = asyncio.Event()
            loop = asyncio.get_running_loop()
            for sig in (signal.SIGINT, signal.SIGTERM):
                loop.add_signal_handler(sig, stop.set)
            await stop.wait()
            await server.stop()

        asyncio.run(serve())

    @sub.command("poll")
    def poll(
        address: Annotated[int, typer.Option(help="Outstation DNP3 address.")],
        port: Annotated[int, typer.Option(help="TCP port on 127.0.0.1.")] = 20000,
        operate: Annotated[
            list[str] | None,
            typer.Option(help="Command TYPE:INDEX=VALUE with TYPE ao (g41v3) or crob (g12v1)."),
        ] = None,
        timeout_s: Annotated[float, typer.Option(help="Response timeout, s.")] = 2.0,
        as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object.")] = False,
    ) -> None:
        """A real integrity poll (and optional commands); prints decoded points and RTT."""
        result = asyncio.run(_poll(port, address, operate or [], timeout_s))
        if as_json:
            print(json.dumps(result))
        else:
            for k, v in result.items():
                print(f"{k}: {v}")

    app.add_typer(sub, name="dnp3")


def _parse_operate(spec: str) -> tuple[str, int, float]:
    try:
        lhs, rhs = spec.split("=", 1)
        typ, idx = lhs.split(":", 1)
        if typ not in ("ao", "crob"):
            raise ValueError(typ)
        return typ, int(idx), float(rhs)
    except ValueError as exc:
        raise InputError(
            f"bad --operate {spec!r}; expected ao:INDEX=VALUE or crob:INDEX=0|1"
        ) from exc


async def _poll(port: int, address: int, operate: list[str], timeout_s: float) -> dict[str, object]:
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

    cmds = [_parse_operate(s) for s in operate]
    omap = OutstationMap("remote", address, (), (), (), (), ())
    master = LiveMaster(omap, port, MasterConfig(response_timeout_s=timeout_s))
    try:
        await master.connect(reset_link=True)
    except (OSError, TimeoutError) as exc:
        raise InputError(f"cannot reach a DNP3 outstation at 127.0.0.1:{port}: {exc}") from exc
    try:
        res = await master.transact(master.session.integrity_poll())
        out: dict[str, object] = {"port": port, "address": address, "rtt_ms": res.rtt_ms}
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
        results = []
        for typ, idx, val in cmds:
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
