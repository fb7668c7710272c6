"""One page's controls: sign-in, session, procedure, abort, lamp, faults, chamber and PPU, sources, replay.

Built per viser client (client.gui), so one viewer's half-typed parameters are not another's, and a page can only
reach the widgets it was given. Every button goes through the Commander, which checks the operator token on the
server and logs the command with who sent it. A hazardous command (bridge/hazards.toml) the Commander holds back
is shown in a dialog naming it, its arguments and who sends it; only its Confirm button sends it.
"""

from __future__ import annotations

import json

import viser

from bridge import messages as m
from bridge.em_model import N_FACES
from bridge.interlock import InterlockConfig
from bridge.routing import CHANNELS
from dashboard.access import MODES, Commander, Outcome
from dashboard.config import DashboardConfig
from dashboard.status import block, esc
from rig.faults import (CAMERA_KINDS, CAMERA_TARGET, CHAMBER_KINDS, CHAMBER_TARGET, GAUGE_KINDS, GAUGE_TARGET,
                        MAG_TARGET, SENSOR_KINDS, THRUSTER_KINDS, gyro_target, sun_target, thruster_target)

# The rig's fault kinds and targets (rig/faults.py, bridge.em_model): one list, so the page offers every one there is
FAULT_KINDS = (*dict.fromkeys((*SENSOR_KINDS, *THRUSTER_KINDS, *CAMERA_KINDS, *CHAMBER_KINDS, *GAUGE_KINDS)), "clear")


def fault_targets(n_thrusters: int) -> tuple[str, ...]:
    return (tuple(map(sun_target, range(N_FACES))) + tuple(map(gyro_target, range(N_FACES))) + (MAG_TARGET,)
            + tuple(map(thruster_target, range(n_thrusters))) + (CAMERA_TARGET, CHAMBER_TARGET, GAUGE_TARGET))


class Controls:
    """The control widgets of one client, placed in the caller's current GUI container."""

    def __init__(self, client: viser.ClientHandle, commander: Commander, cfg: DashboardConfig,
                 default_name: str) -> None:
        self.client, self.commander = client, commander
        gui = client.gui
        cid = client.client_id
        self.name = gui.add_text("Operator name", default_name, hint="logged with every command you send")
        access = commander.access
        self.role = gui.add_markdown(self._role_text())
        if access.required:
            self.token = gui.add_text("Operator token", "", hint="required to command when not on loopback")
            gui.add_button("Sign in").on_click(lambda _e: self._sign_in())
        # First and always in reach: stops the running procedure and commands every thruster off.
        gui.add_button("ABORT (thrusters off)", color="red").on_click(lambda _e: self._op("abort"))

        with gui.add_folder("Session"):
            gui.add_button("Start session").on_click(lambda _e: self._op("start_session"))
            gui.add_button("Stop session").on_click(lambda _e: self._op("stop_session"))
        with gui.add_folder("Procedure"):
            names = tuple(cfg.procedures) or ("none",)
            self.procedure = gui.add_dropdown("Procedure", names, initial_value=names[0])
            self.params = gui.add_text("Parameters (JSON)", json.dumps(cfg.procedures.get(names[0], {})),
                                       multiline=True)

            async def load_params(_e: object) -> None:
                # A coroutine, not a function: viser runs a plain callback on a thread pool, so a Start clicked
                # right after a new choice could read the last procedure's parameters first; a coroutine runs on
                # the event loop before the click's message is handled.
                self.params.value = json.dumps(cfg.procedures.get(self.procedure.value, {}))

            self.procedure.on_update(load_params)
            gui.add_button("Start procedure", color="green").on_click(lambda _e: self._start_procedure())
        with gui.add_folder("Lamp", expand_by_default=False):
            gui.add_markdown("Moves the simulated rig's lamp (the real one is moved by hand).")
            self.lamp_mode = gui.add_dropdown("Mode", ("fixed", "circle"), initial_value="fixed")
            self.lamp_az = gui.add_number("Azimuth (deg)", 180.0, step=1.0)
            self.lamp_rate = gui.add_number("Rate (deg/s)", 0.0, step=0.1)
            self.lamp_dist = gui.add_number("Distance (m)", 1.0, min=0.1, step=0.05)
            self.lamp_on = gui.add_checkbox("On", True)
            self.lamp_intensity = gui.add_slider("Intensity", min=0.0, max=1.0, step=0.05, initial_value=1.0)
            gui.add_button("Send lamp command").on_click(lambda _e: self._lamp())
        with gui.add_folder("Fault injection", expand_by_default=False):
            gui.add_markdown("Faults act on the simulated parts (rig sensors, thrusters, camera, chamber, gauge).")
            targets = fault_targets(cfg.em.n_thrusters)
            self.fault_target = gui.add_dropdown("Target", targets, initial_value=targets[0])
            self.fault_kind = gui.add_dropdown("Kind", FAULT_KINDS, initial_value=FAULT_KINDS[0])
            self.fault_value = gui.add_number("Value", 0.0, hint="bias, sigma, delay s, efficiency, arc A, "
                                                                 "leak Pa m^3/s or vent m^3/s")
            self.fault_duration = gui.add_number("Duration (s, 0 = until cleared)", 0.0, min=0.0)
            gui.add_button("Inject fault").on_click(lambda _e: self._fault())
        with gui.add_folder("Chamber and PPU", expand_by_default=False):
            gui.add_markdown("The PPU's high voltage, and the thrust interlock's override (explicit, logged, "
                             "for a limited time).")
            gui.add_button("HV on").on_click(lambda _e: self._notify(
                self.commander.hv(self._cid, self.name.value, True), "HV on"))
            gui.add_button("HV off").on_click(lambda _e: self._notify(
                self.commander.hv(self._cid, self.name.value, False), "HV off"))
            self.override_reason = gui.add_text("Override reason", "", hint="logged with the override")
            self.override_s = gui.add_number("Override for (s)", 60.0, min=1.0, max=InterlockConfig.override_max_s,
                                             step=10.0)
            gui.add_button("Override interlock", color="orange").on_click(lambda _e: self._override())
            gui.add_button("Clear override").on_click(lambda _e: self._op("interlock_override_clear"))
        with gui.add_folder("Sensor sources", expand_by_default=False):
            self.sources: dict[str, viser.GuiDropdownHandle] = {}
            self._shown: dict[str, str] = {}
            for ch in CHANNELS:
                dd = gui.add_dropdown(ch, MODES, initial_value="auto")
                dd.on_update(lambda e, ch=ch: self._source(e, ch))
                self.sources[ch] = dd
        with gui.add_folder("Replay a session", expand_by_default=False):
            self.replay_path = gui.add_text("Recording (.mcap)", "", hint="a session file on the testbed host")
            self.replay_speed = gui.add_number("Speed (0: flat out)", 1.0, min=0.0, step=0.5)
            gui.add_button("Replay").on_click(lambda _e: self._op(   # the arguments of `hil replay`
                "replay", session=self.replay_path.value, speed=self.replay_speed.value))
        self._cid = cid

    def _role_text(self) -> str:
        access = self.commander.access
        if not access.required:
            return "You may command (dashboard on loopback)."
        signed = access.operator(self.client.client_id, "") is not None
        return "✅ Signed in as operator." if signed else "👁 Viewer: sign in with the operator token to command."

    def _sign_in(self) -> None:
        ok = self.commander.access.sign_in(self._cid, self.name.value, self.token.value)
        self.commander.node.event("info" if ok else "warning", "operator_sign_in",
                                  f"client {self._cid} ({self.name.value or 'no name'}) "
                                  f"{'signed in' if ok else 'gave a wrong token'}", client=self._cid)
        self.token.value = ""
        self.role.content = self._role_text()

    def _notify(self, sent: Outcome, what: str) -> None:
        if sent.confirm is not None:
            self._ask(sent)
        elif not sent:
            self.client.add_notification("Refused", f"{what}: {sent.reason}", color="red", auto_close_seconds=5.0)

    def _ask(self, held: Outcome) -> None:
        """The confirmation of a hazardous command: a dialog naming it and its arguments; Cancel sends nothing."""
        hazard, confirm, gui = held.hazard, held.confirm, self.client.gui
        with gui.add_modal(f"Hazardous command: {hazard.name}") as modal:
            gui.add_html(block(f"<b>{esc(held.what)}</b>: {esc(hazard.why)}.<br><code>{esc(held.command)}</code><br>"
                               f"Sent as <b>{esc(self.name.value or 'operator')}</b> and logged."))

            def send(_e: viser.GuiEvent) -> None:
                modal.close()
                self._notify(confirm(), held.what)

            def cancel(_e: viser.GuiEvent) -> None:
                modal.close()
                self.commander.node.count("hazardous_cancelled")

            gui.add_button(f"Confirm: {hazard.name}", color="red").on_click(send)
            gui.add_button("Cancel").on_click(cancel)

    def _op(self, action: str, **args: object) -> None:
        self._notify(self.commander.operator_command(self._cid, self.name.value, action, args), action)

    def _start_procedure(self) -> None:
        try:
            params = json.loads(self.params.value or "{}")
            if not isinstance(params, dict):
                raise ValueError("expected a JSON object")
        except ValueError as exc:
            self.client.add_notification("Bad parameters", f"{exc}", color="red", auto_close_seconds=5.0)
            return
        self._op("start_procedure", name=self.procedure.value, params=params)

    def _override(self) -> None:
        reason = self.override_reason.value.strip()
        if not reason:
            self.client.add_notification("Refused", "interlock override: give a reason (it is logged)", color="red",
                                         auto_close_seconds=5.0)
            return
        self._op("interlock_override", reason=reason, duration_s=float(self.override_s.value))

    def _lamp(self) -> None:
        cmd = m.LampCommand(t=0.0, source="sim", mode=self.lamp_mode.value, azimuth_deg=self.lamp_az.value,
                            rate_deg_s=self.lamp_rate.value, distance_m=self.lamp_dist.value,
                            on=self.lamp_on.value, intensity=self.lamp_intensity.value)
        self._notify(self.commander.lamp(self._cid, self.name.value, cmd), "lamp")

    def _fault(self) -> None:
        self._notify(self.commander.fault(self._cid, self.name.value, self.fault_target.value, self.fault_kind.value,
                                          self.fault_value.value, self.fault_duration.value), "fault")

    def _source(self, event: viser.GuiEvent, channel: str) -> None:
        if event.client is None:
            return  # set by the server to show the router's map, not an operator's request
        sent = self.commander.source(self._cid, self.name.value, channel, self.sources[channel].value)
        self._notify(sent, f"source {channel}")
        if not sent:
            self.sources[channel].value = self._shown.get(channel, "auto")

    def show_sources(self, selections: dict[str, m.SourceSelection]) -> None:
        """Show the router's map: each channel's mode in its switch, the source in use in its label."""
        for ch, dd in self.sources.items():
            sel = selections.get(ch)
            if sel is None:
                continue
            self._shown[ch] = dd.value = sel.mode
            dd.label = f"{ch} → {sel.selected}"
