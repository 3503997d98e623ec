"""The fast path of :class:`~gridresponder.cyber.sim_channel.Dnp3Channel` (``config.fast``).

The same exchanges, frames and outcomes as the codec path, in fewer steps:

* the master's requests come from :class:`~gridresponder.cyber.master_fast.MasterTemplates`
  (polls and the start-up requests: one frame per SEQ pair, encoded once; commands: laid out
  from a per-device-set template and framed with memoised block CRCs);
* each outstation is a :class:`~gridresponder.cyber.outstation_fast.FastOutstation`, which
  checks and decodes those requests itself and answers with the codec's octets;
* the IDS keeps its verdicts on frames it has found clean (a pure function of the octets) and
  passes a frame whose rule-relevant octets match a clean one once its CRCs check
  (:class:`~gridresponder.cyber.ids.Ids` ``clean_heads``);
* the templates and memos outlive ``reset`` (the sessions, outstations and IDS are new each
  episode, as on the codec path; only pure memos are kept);
* ``Dnp3Channel.send_values`` / ``Dnp3Channel.poll_values`` give the env its per-device lists
  without a ``CommandOutcome`` / ``Telemetry`` per device.

The network model, the IDS rules and the master's timeout and retries are the codec path's own
(:class:`~gridresponder.cyber.sim_parts._Transport`): every frame still crosses the simulated
network and passes the IDS as its octets, and the same random draws are made in the same order.
Requests that need more than one transport segment, and anything an outstation's fast decoder
declines, go through the codec. ``tests/cyber/test_fast_path.py`` runs both paths frame for
frame.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

from gridresponder.cyber.dnp3.app import decode_apdu
from gridresponder.cyber.ids import Ids
from gridresponder.cyber.master import MasterConfig, RequestKind
from gridresponder.cyber.master_fast import FastMasterSession, MasterTemplates
from gridresponder.cyber.outstation import Outstation
from gridresponder.cyber.outstation_fast import FastOutstation, OutstationMemo
from gridresponder.cyber.points import OutstationMap
from gridresponder.cyber.sim_parts import _point_names, _Station, _Transport
from gridresponder.errors import InputError

#: Frames the fast path's IDS verdict memo holds (kept across episodes).
_IDS_CLEAN_MAX = 1 << 15
#: A send plan: per outstation (in the codec's order), its devices and their positions.
_SendPlan = list[tuple[_Station, tuple[str, ...], list[int]]]


class _FastTransport(_Transport):
    """Fast-path exchanges over the codec path's transport (see the module docstring)."""

    _stations: dict[str, _Station]
    _station_list: list[_Station]
    _device_station: dict[str, _Station]
    rtt_ms: dict[str, float]
    now_s: float

    def _init_fast(self) -> None:
        self._memos: dict[str, tuple[MasterTemplates, OutstationMemo]] = {}
        self._send_plans: dict[tuple[str, ...], _SendPlan] = {}
        self._ids_clean: set[bytes] = set()
        self._ids_heads: set[bytes] = set()

    def _new_ids(self) -> Ids:
        """A fresh IDS; on the fast path it keeps the verdict memo of the previous one."""
        if self.config.fast:
            return Ids(
                self.config.ids,
                clean=self._ids_clean,
                clean_max=_IDS_CLEAN_MAX,
                clean_heads=self._ids_heads,
            )
        return Ids(self.config.ids)

    def _fast_parts(
        self, om: OutstationMap, served: Outstation | None, config: MasterConfig
    ) -> tuple[Outstation, FastMasterSession]:
        """This episode's outstation (unless served) and master session, on the kept memos."""
        memos = self._memos.get(om.name)
        if memos is None:
            memos = self._memos[om.name] = (MasterTemplates(om, config), OutstationMemo())
        outstation = served if served is not None else FastOutstation(om, memo=memos[1])
        return outstation, FastMasterSession(om, config, memos[0])

    def _fast_exchange(
        self, st: _Station, kind: RequestKind, seq: int, frame: bytes, t0: float
    ) -> tuple[bytes | None, float, bool]:
        """:meth:`_exchange` of one request frame; straight-line when the paths are simple.

        The first attempt over lossless, unflooded paths to a fast outstation, answered with
        one frame (the usual case), in one place; anything else, and the retries, through
        :meth:`_exchange`.
        """
        up, down, fast, sess = st.up, st.down, st.respond_fast, st.fast_session
        if fast is None or sess is None or st.offline or not (up.simple and down.simple):
            return self._exchange(st, kind, seq, (frame,), t0, fast)
        net, tap = self.network, self._wire_tap
        arr = net.send_simple(up, len(frame), t0)
        if tap is not None:
            tap(self._master_node, st.rtu, t0, arr, frame)
        self.ids.inspect_frame(arr, self._master_ip, st.ip, frame)
        replies = fast(frame, arr)
        if replies is None:
            replies = st.outstation.respond(frame, arr)
        t_out = arr + self._processing_s
        if len(replies) == 1 and replies[0][1] is not None and replies[0][0][3] == 0x44:
            rf, ud = replies[0]
            t_resp = net.send_simple(down, len(rf), t_out)
            if tap is not None:
                tap(st.rtu, self._master_node, t_out, t_resp, rf)
            got = sess.accept(ud, seq)  # type: ignore[arg-type]
        else:
            got, t_resp = self._replies(st, seq, replies, t_out)
        rtt = t_resp - t0
        if got is not None and rtt <= self.config.master.response_timeout_s:
            self._log.append((st.map.name, kind, t0, rtt * 1e3, False, 1, got[2], got[3]))
            return got, rtt * 1e3, False
        return self._exchange(st, kind, seq, (frame,), t0, fast, first=2)

    def _fixed_exchange(
        self, st: _Station, kind: RequestKind, t0: float
    ) -> tuple[bytes | None, float, bool]:
        """A templated class-0 READ, integrity poll or clear-restart WRITE transaction."""
        sess = st.fast_session
        assert sess is not None
        frame, seq = sess.fixed_frame(kind)
        return self._fast_exchange(st, kind, seq, frame, t0)

    def _operate_fast(
        self, st: _Station, devices: tuple[str, ...], values: Sequence[float], t0: float
    ) -> tuple[list[bool], float, bool]:
        """DIRECT_OPERATE ``devices`` → ``values`` (floats) on one outstation.

        Returns:
            Delivered per device, the RTT in ms and the timed-out flag.
        """
        sess = st.fast_session
        assert sess is not None
        got = sess.direct_operate_frame(devices, values)
        if got is None:  # more than one segment: the codec's request
            req = sess.direct_operate_commands(dict(zip(devices, values, strict=True)))
            body = req.body
            frag, rtt_ms, timed_out = self._exchange(
                st, req.kind, req.seq, req.frames, t0, st.respond_fast
            )
        else:
            frame, seq, body = got
            frag, rtt_ms, timed_out = self._fast_exchange(st, "direct_operate", seq, frame, t0)
        if frag is None:
            return [False] * len(devices), rtt_ms, timed_out
        if frag[4:] == body:  # echo identical to the request: all SUCCESS
            return [True] * len(devices), rtt_ms, timed_out
        statuses = sess.command_statuses(decode_apdu(frag))
        return [statuses.get(d) == 0 for d in devices], rtt_ms, timed_out

    def _read_station_fast(self, st: _Station, t_now: float, step_s: float) -> None:
        """Class-0 READ of one outstation: its ``last``, ``age_s``, ``rtt_ms``, ``timed_out``."""
        st.t_read_s = t_now
        sess = st.fast_session
        assert sess is not None
        frame, seq = sess.poll_frame()
        frag, rtt_ms, timed_out = self._fast_exchange(st, "class0", seq, frame, t_now)
        if frag is not None:
            last = sess.held(frag)
            if last is None:
                meas = sess.measurements(decode_apdu(frag))
                last = {d: meas.get(d, {}) for d in st.names}
            st.last = last
            st.age_s = 0.0
            if frag[2] & 0x80 and st.clears_restart:  # IIN1.7: the outstation restarted
                self._fixed_exchange(st, "clear_restart", t_now + rtt_ms / 1e3)
        else:
            st.age_s += step_s
        st.rtt_ms, st.timed_out = rtt_ms, timed_out
        rtts = self.rtt_ms
        for name in st.names:
            rtts[name] = rtt_ms

    def _read_all_fast(self, dt_s: float | None) -> None:
        t_now = self.now_s
        for st in self._station_list:
            self._read_station_fast(st, t_now, (t_now - st.t_read_s) if dt_s is None else dt_s)

    def _send_plan(self, devices: tuple[str, ...]) -> _SendPlan:
        """Group ``devices`` per outstation as ``send`` does (cached per device tuple).

        Raises:
            InputError: an unknown or repeated device.
        """
        plan = self._send_plans.get(devices)
        if plan is None:
            if len(set(devices)) != len(devices):
                raise InputError(f"repeated device in {devices}")
            groups: dict[str, tuple[_Station, list[str], list[int]]] = {}
            for k, d in enumerate(devices):
                st = self._device_station.get(d)
                if st is None:
                    raise InputError(f"Dnp3Channel has no device {d!r}")
                g = groups.setdefault(st.map.name, (st, [], []))
                g[1].append(d)
                g[2].append(k)
            plan = [(st, tuple(names), pos) for st, names, pos in groups.values()]
            if len(self._send_plans) > 64:
                self._send_plans.clear()
            self._send_plans[devices] = plan
        return plan

    def _send_values_fast(self, devices: tuple[str, ...], values: Sequence[float]) -> list[bool]:
        out = [False] * len(devices)
        t0 = self.now_s
        for st, names, pos in self._send_plan(devices):
            if len(pos) == 1:
                k = pos[0]
                out[k] = self._operate_fast(st, names, (float(values[k]),), t0)[0][0]
                continue
            oks, _, _ = self._operate_fast(st, names, [float(values[k]) for k in pos], t0)
            for k, ok in zip(pos, oks, strict=True):
                out[k] = ok
        return out

    def _values_of(
        self, devices: Sequence[str]
    ) -> tuple[list[Mapping[str, float]], list[bool], list[float], list[float]]:
        """Per device: values held, timed-out flag, RTT (ms) and age (s) of its last READ."""
        stations = self._device_station
        vals: list[Mapping[str, float]] = []
        timed_out: list[bool] = []
        rtt_ms: list[float] = []
        age_s: list[float] = []
        for d in devices:
            st = stations[d]
            v = st.last.get(d)
            vals.append(v if v is not None else dict.fromkeys(_point_names(st.map, d), math.nan))
            timed_out.append(st.timed_out)
            rtt_ms.append(st.rtt_ms)
            age_s.append(st.age_s)
        return vals, timed_out, rtt_ms, age_s
