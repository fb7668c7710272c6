"""The chamber's gauge over a real pty: a simulated Pfeiffer TPG 26x speaking the controller's protocol, the driver
(pyserial) reading it, the gauge node publishing it, and the router's interlock closing when the gauge goes dead."""

from __future__ import annotations

import threading

import pytest

from bridge import messages as m
from bridge.interlock import PermitGate
from rig.gauge.node import GaugeNode
from rig.gauge.sim_gauge import SimulatedGauge
from rig.gauge.tpg import GaugeError, TpgGauge, open_serial
from conftest import spawn_hil, wait_for

pytestmark = pytest.mark.timeout(120)


def test_driver_reads_the_pressure_and_counts_what_the_line_does_wrong():
    with SimulatedGauge(2.5e-3, unit=0) as device:  # the controller shows mbar: 2.5e-5 mbar on the wire
        port = open_serial(device.path)
        gauge = TpgGauge(port, timeout_s=0.2)
        try:
            r = gauge.read()
            assert (r.status, r.raw) == ("ok", "0,2.5000E-05") and r.pressure_pa == pytest.approx(2.5e-3)
            device.unit = 2  # Pa, set at the front panel: read with every reading, never misread
            device.garbage = b"\xff\x00noise"  # line noise before the <ACK>: counted, the reading still good
            assert gauge.read().pressure_pa == pytest.approx(2.5e-3) and gauge.stats.garbage_bytes == 7
            failures = []
            for fault in ("partial", "nak", "silent"):
                setattr(device, fault, True)
                with pytest.raises(GaugeError) as err:
                    gauge.read()
                failures.append(err.value.kind)
                device.silent = False
                assert gauge.read().pressure_pa == pytest.approx(2.5e-3)  # resynchronised, back to good readings
            assert failures == ["partial", "nak", "timeout"]
            s = gauge.stats
            assert (s.partial_lines, s.naks, s.timeouts, s.last_error_word) == (1, 1, 1, "0001")
            assert s.readings == 5 and s.resyncs == 3
            device.status = 3  # sensor error: a status, no pressure
            r = gauge.read()
            assert r.status == "sensor_error" and r.pressure_pa is None
            device.garbage = b"1,9.9E+99\r\n"  # a reply line that is no reply: garbage, then the real one is stale
            device.status = 0
            with pytest.raises(GaugeError):
                gauge.read()
            assert gauge.stats.garbage_lines >= 1
        finally:
            port.close()


def test_a_dead_gauge_closes_the_interlock(make_node, deployment):
    """Gauge node and router (`hil route`, the interlock's authority, trusting the gauge: chamber=hw) on a private
    bus: readings below the limit permit; the controller going silent is counted, is an event, and closes the
    interlock (fail safe) with the reason; a gate that hears nothing more is closed too."""
    probe = make_node("probe")
    verdicts: list[m.Interlock] = []
    events: list[m.SessionEvent] = []
    pressures: list[m.ChamberPressure] = []
    gate = PermitGate(fresh_s=1.0)
    probe.subscribe(probe.keys.interlock, lambda msg, _k: (verdicts.append(msg), gate.update(msg)), m.Interlock)
    probe.subscribe(probe.keys.session("event"), lambda msg, _k: events.append(msg), m.SessionEvent)
    probe.subscribe(probe.keys.pressure(), lambda msg, _k: pressures.append(msg), m.ChamberPressure)
    route = spawn_hil("route", "--source", "chamber=hw", "--limit-pa", "0.01", "--fresh-s", "1.0",
                      "--rendezvous", deployment.rendezvous)
    stop = threading.Event()
    with SimulatedGauge(1.0e-3) as device:
        port = open_serial(device.path)
        node = GaugeNode(make_node("gauge"), TpgGauge(port, timeout_s=0.2), "tpg", poll_s=0.1)
        thread = threading.Thread(target=node.run, args=(stop,))
        thread.start()
        try:
            wait_for(lambda: verdicts and verdicts[-1].permit, timeout=60)
            assert "1e-03 Pa below" in verdicts[-1].reason.replace("0.001", "1e-03")
            assert pressures[-1].source == "hw" and pressures[-1].pressure_pa == pytest.approx(1.0e-3)
            device.garbage = b"\x00\x01\x02"
            wait_for(lambda: node.node.counters.get("gauge_garbage_bytes", 0) >= 3)
            device.silent = True  # dead: the controller answers nothing any more
            wait_for(lambda: verdicts[-1].permit is False, timeout=20)
            assert "silent" in verdicts[-1].reason and verdicts[-1].pressure_pa is None
            assert gate.closed_because(probe.now())
            wait_for(lambda: node.node.counters.get("gauge_timeouts", 0) >= 3)
            wait_for(lambda: any(e.kind == "gauge_silent" for e in events))
            assert any(e.kind == "interlock" and "CLOSED" in e.text for e in events)
            device.silent = False
            wait_for(lambda: verdicts[-1].permit, timeout=20)  # back when readings come back
        finally:
            stop.set()
            thread.join(timeout=10)
            port.close()
            route.terminate()
            route.wait(timeout=20)
