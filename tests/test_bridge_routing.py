"""Sensor-source routing on a real bus: auto fails over to simulation when the hardware goes silent or out of
limits, within one control cycle, injects the simulated value into the EM meanwhile, and comes back."""

from __future__ import annotations


from bridge import messages as m
from bridge.node import Node
from bridge.routing import Router, RoutingConfig
from conftest import linked, wait_for


class StampClock:
    """The router's clock for a test that publishes samples faster than real time: testbed time is the newest
    stamp sent, as it would be in a real-time run paced by the wall clock."""

    t = 0.0

    def now(self) -> float:
        return self.t


def caught_up(receiver: Node, sender: Node, keys: list[str]) -> None:
    """Wait until `receiver` has handled everything `sender` has put on `keys` (its delivery ledger): a test that
    drives a StampClock moves time on only then, as a real-time run's 0.1 s ticks would find a router that keeps
    up. Without it a loaded machine's late delivery (the test compresses 0.1 s into 5 ms) reads as the hardware
    falling silent."""
    wait_for(lambda: all(receiver.ledger()[0].get(key, {}).get(sender.name, 0) >= sender.published[key]
                         for key in keys))


def test_auto_failover_and_recovery(make_node) -> None:
    route_node, src, probe = make_node("route"), make_node("src"), make_node("probe")
    clock = StampClock()
    route_node.attach_clock(clock)
    Router(route_node, RoutingConfig(modes={"sun/3": "auto", "truth": "auto"}, stale_s=0.2, recover_s=0.25))
    k = src.keys
    selected: list[m.SunSensor] = []
    injections: list[m.SensorInjection] = []
    events: list[m.SessionEvent] = []
    probe.subscribe(k.sun(3), lambda x, _k: selected.append(x), m.SunSensor)
    probe.subscribe(k.em_injections, lambda x, _k: injections.append(x), m.SensorInjection)
    probe.subscribe(k.session("event"), lambda x, _k: events.append(x), m.SessionEvent)
    linked(src, k.sun(3, "hw"), k.sun(3, "sim"))
    linked(route_node, k.sun(3), k.session("event"))  # (the injections' subscription was declared between them)

    def tick(t: float, hw: float | None) -> None:
        clock.t = t
        if hw is not None:
            src.publish(k.sun(3, "hw"), m.SunSensor(t=t, source="hw", face=3, voltage_mv=hw))
        src.publish(k.sun(3, "sim"), m.SunSensor(t=t, source="sim", face=3, voltage_mv=40.0))
        caught_up(route_node, src, [k.sun(3, "hw"), k.sun(3, "sim")])

    t = 0.0
    for _ in range(10):            # hardware healthy: after 0.25 s of good samples the channel is on hw
        t += 0.1
        tick(t, 41.0)
    for _ in range(10):            # hardware dies at t=1.0
        t += 0.1
        tick(t, None)
    for _ in range(10):            # and comes back
        t += 0.1
        tick(t, 41.0)
    for _ in range(3):             # then reads nonsense: out of limits switches at once
        t += 0.1
        tick(t, 5000.0)
    wait_for(lambda: len([e for e in events if e.kind == "source_switch"]) >= 4)
    switches = [e for e in events if e.kind == "source_switch"]
    assert [s.data["selected"] for s in switches] == ["hw", "sim", "hw", "sim"]
    assert "silent" in switches[1].data["reason"] and "5000" in switches[3].data["reason"]
    wait_for(lambda: selected and selected[-1].t >= t - 1e-6)
    # every instant is covered by the selected stream, with no gap beyond the 0.5 s control cycle
    times = sorted({round(s.t, 3) for s in selected})
    assert max(b - a for a, b in zip(times, times[1:])) < 0.5
    on_sim = [s for s in selected if 1.0 < s.t < 2.0]
    assert on_sim and all(s.source == "sim" for s in on_sim if s.t > 1.35)
    # while on sim the EM got the simulated value; on recovery it was told to stop injecting
    assert any(i.active and i.face == 3 and i.values == [40.0] for i in injections)
    assert any(not i.active for i in injections)


def test_truth_follows_camera_and_falls_back(make_node) -> None:
    route_node, src, probe = make_node("route"), make_node("src"), make_node("probe")
    clock = StampClock()
    route_node.attach_clock(clock)
    Router(route_node, RoutingConfig(modes={"truth": "auto"}, stale_s=0.2, recover_s=0.1))
    k = src.keys
    truth: list[m.TruthAttitude] = []
    probe.subscribe(k.truth(), lambda x, _k: truth.append(x), m.TruthAttitude)
    linked(src, k.vision_angle, k.truth("sim"))
    linked(route_node, k.truth())
    for i in range(1, 21):
        t = i * 0.05
        clock.t = t
        lost = 0.5 < t < 0.8
        src.publish(k.vision_angle, m.VisionAngle(t=t, source="vision", frame_index=i,
                                                  angle_deg=None if lost else 10.0, rate_deg_s=None if lost else 0.0,
                                                  quality=0.0 if lost else 1.0, dots=0 if lost else 4, lost=lost,
                                                  reason="black frame" if lost else ""))
        src.publish(k.truth("sim"), m.TruthAttitude(t=t, source="sim", q=(0, 0, 0, 1), w=(0, 0, 0),
                                                    angle_deg=10.02, rate_deg_s=0.0))
        caught_up(route_node, src, [k.vision_angle, k.truth("sim")])
    wait_for(lambda: truth and truth[-1].t >= 1.0 - 1e-9)
    by_t = {round(x.t, 3): x.source for x in truth}
    assert by_t[0.3] == "vision" and by_t[0.6] == "sim" and by_t[1.0] == "vision"


def test_the_ppu_channel_routes_the_em_link_by_default(make_node) -> None:
    """Channel `ppu`: `hw` in the testbed default (the PPU is on the EM), so only the link's report reaches
    actuator/ppu; `sim` selects the rig's model; neither is ever injected into the EM."""
    from bridge.em_model import EMConfig

    route_node, src, probe = make_node("route"), make_node("src"), make_node("probe")
    route_node.attach_clock(StampClock())
    config = RoutingConfig.for_em(EMConfig())
    assert config.modes["ppu"] == "hw"
    router = Router(route_node, config)
    k = src.keys
    selected: list[m.PpuTelemetry] = []
    injections: list[m.SensorInjection] = []
    probe.subscribe(k.ppu(), lambda x, _k: selected.append(x), m.PpuTelemetry)
    probe.subscribe(k.em_injections, lambda x, _k: injections.append(x), m.SensorInjection)

    def report(t: float, origin: str) -> m.PpuTelemetry:
        return m.PpuTelemetry(t=t, source=origin, voltage_v=[1300.0 if origin == "hw" else 1200.0],
                              current_a=[2e-4], polarity=[1], hv_enabled=[True], thrust_est_n=[1e-5])

    wait_for(lambda: src.publish(k.ppu("hw"), report(0.0, "hw")) or selected, every=0.1)
    src.publish(k.ppu("sim"), report(0.1, "sim"))
    src.publish(k.ppu("hw"), report(0.5, "hw"))
    wait_for(lambda: any(s.t == 0.5 for s in selected))
    assert {s.source for s in selected} == {"hw"}
    router.on_sample("ppu", "sim", report(0.6, "sim"))  # the operator's switch to the model, driven directly
    router.routes["ppu"].mode = router.routes["ppu"].selected = "sim"
    router.on_sample("ppu", "sim", report(0.7, "sim"))
    wait_for(lambda: any(s.source == "sim" for s in selected))
    assert not injections
