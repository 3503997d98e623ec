"""Live asyncio TCP on loopback, and interoperability with dnp3py both ways."""

from __future__ import annotations

import asyncio

import pytest

from gridresponder.cyber.live import LiveMaster, OutstationServer, flood_connections
from gridresponder.cyber.outstation import Outstation
from gridresponder.cyber.points import WSCC9_DEMO_DEVICES, build_point_map

PMAP = build_point_map(WSCC9_DEMO_DEVICES)
C = PMAP.outstations[2]


def run(coro):
    return asyncio.run(asyncio.wait_for(coro, 20))


def test_live_poll_operate_and_flood_alert() -> None:
    async def main() -> None:
        o = Outstation(C)
        o.update_many({"Battery 1": {"soc": 0.4}})
        server = OutstationServer([Outstation(PMAP.outstations[0]), o], port=0)
        await server.start()
        try:
            m = LiveMaster(C, server.port)
            await m.connect(reset_link=True)
            meas, res = await m.poll()
            assert not res.timed_out and meas["Battery 1"]["soc"] == pytest.approx(0.4)
            r = await m.transact(
                m.session.direct_operate(m.session.command_points({"Battery 1": 3.0}))
            )
            assert r.apdu is not None and m.session.command_statuses(r.apdu) == {"Battery 1": 0}
            # garbage on the stream: counted, the session keeps working
            assert m._writer is not None
            m._writer.write(b"\x05\x64\x05\xc4garbage-garbage")
            meas, res = await m.poll()
            assert not res.timed_out
            assert o.stats.total_decode_errors >= 1
            n = await flood_connections(server.port, max_connections=30, max_duration_s=3.0)
            assert n == 30
            await asyncio.sleep(0.05)
            assert any(a.sid == 5000001 for a in server.ids.drain())
            await m.close()
        finally:
            await server.stop()

    run(main())


def test_dnp3py_master_polls_our_outstation() -> None:
    from dnp3.master.config import MasterConfig as PyMasterConfig
    from dnp3.master.master import Master as PyMaster
    from dnp3.master.tcp_runner import MasterTcpRunner

    async def main() -> None:
        o = Outstation(C)
        o.update_many({"Battery 1": {"p_mw": -1.5, "soc": 0.625}, "Capacitor 2": {"status": 1.0}})
        server = OutstationServer([o], port=0)
        await server.start()
        try:
            pm = PyMaster(config=PyMasterConfig(address=1, outstation_address=C.address))
            runner = MasterTcpRunner(
                master=pm, host="127.0.0.1", port=server.port, response_timeout=5.0
            )
            await runner.open()
            try:
                await runner.integrity_poll()
            finally:
                await runner.close()
            ai = pm.handler.analog_inputs
            bi = pm.handler.binary_inputs
            soc = C.lookup("ai", "Battery 1", "soc")
            p = C.lookup("ai", "Battery 1", "p_mw")
            st = C.lookup("bi", "Capacitor 2", "status")
            assert soc and p and st
            assert ai[soc.index].value == pytest.approx(0.625)
            assert ai[p.index].value == pytest.approx(-1.5)
            assert bi[st.index].value is True
        finally:
            await server.stop()

    run(main())


def test_our_master_polls_dnp3py_outstation() -> None:
    from dnp3.outstation.config import OutstationConfig
    from dnp3.outstation.outstation import Outstation as PyOutstation
    from dnp3.outstation.tcp_runner import OutstationTcpRunner

    async def main() -> None:
        po = PyOutstation(config=OutstationConfig(address=C.address, master_address=1))
        for i in range(len(C.ai)):
            po.database.add_analog_input(i, value=0.0)
        for i in range(len(C.bi)):
            po.database.add_binary_input(i, value=False)
        po.database.update_analog_input(C.lookup("ai", "Battery 1", "p_mw").index, -2.0)  # type: ignore[union-attr]
        po.database.update_analog_input(C.lookup("ai", "OLTC 3-6", "tap_pos").index, 3.0)  # type: ignore[union-attr]
        po.database.update_binary_input(C.lookup("bi", "Capacitor 1", "status").index, True)  # type: ignore[union-attr]
        runner = OutstationTcpRunner(outstation=po, host="127.0.0.1", port=0)
        task = asyncio.create_task(runner.run())
        for _ in range(100):
            if runner.local_address:
                break
            await asyncio.sleep(0.02)
        assert runner.local_address
        try:
            m = LiveMaster(C, runner.local_address[1])
            await m.connect(reset_link=True)
            # class 0 (static data): value updates also create g2/g32 events, which this codec
            # does not decode (an integrity poll would then be a counted UnknownObject error)
            res = await m.transact(m.session.class0_poll())
            assert res.apdu is not None, "no response from dnp3py"
            meas = m.session.measurements(res.apdu)
            # dnp3py's default static variation is g30v1 (int32): integer values
            assert meas["Battery 1"]["p_mw"] == pytest.approx(-2.0)
            assert meas["OLTC 3-6"]["tap_pos"] == pytest.approx(3.0)
            assert meas["Capacitor 1"]["status"] == 1.0
            await m.close()
        finally:
            task.cancel()
            with __import__("contextlib").suppress(BaseException):
                await task

    run(main())
