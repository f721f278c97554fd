"""Carrying out the failsafes' actions (Copter::do_failsafe_action): failsafe.py's
checks say what to do, the navigator does it through this, its part that switches
modes and disarms for a failsafe."""
from __future__ import annotations

import math

from ..common.events import FailsafeTriggered, Severity, StatusText
from ..common.mission import DO_LAND_START
from ..common.modes import Mode
from .failsafe import (ACT_AUTO_LAND_START, ACT_BRAKE_LAND, ACT_LAND, ACT_NONE, ACT_RTL, ACT_SMARTRTL,
                       ACT_SMARTRTL_LAND, ACT_TERMINATE, FailsafeKind)


class FailsafeResponse:
    def __init__(self, nav):
        self._nav = nav     # its set_mode, disarm, emit, seq, ctx, pos_ok

    def carry_out(self, acts) -> None:
        """The FailsafeActions of a check, in order: their events, then disarm or act."""
        nav = self._nav
        for act in acts:
            for ev in act.events:
                nav.emit(ev)
            if act.disarm:
                nav.disarm(force=True)
            elif nav.armed:
                self.do_action(act.action)
                if act.kind is FailsafeKind.EKF and act.action != ACT_NONE:
                    nav.emit(FailsafeTriggered("ekf", f"EKF Failsafe: changed to {nav.mode.value} Mode",
                                               Severity.CRITICAL))

    def pilot_changed(self, p) -> None:
        """The sticks (PilotInput) changed: a live pilot's input stopping, or coming
        back, is the radio failsafe's (failsafe.py Failsafes.radio)."""
        nav = self._nav
        was, nav.ctx.pilot = nav.ctx.pilot.live, p
        if was != p.live:
            act = nav.failsafes.radio(p.live, nav.armed, nav.landed, nav.mode)
            if act is not None:
                self.carry_out((act,))

    def do_action(self, action: int) -> None:
        """Copter::do_failsafe_action."""
        nav = self._nav
        if action == ACT_NONE:
            return
        if action == ACT_LAND:
            nav.set_mode(Mode.LAND)
        elif action in (ACT_RTL, ACT_SMARTRTL):
            if action == ACT_SMARTRTL:
                nav.emit(StatusText("SmartRTL Unavailable, Trying RTL Mode", Severity.WARNING))
            self._rtl_or_land()
        elif action == ACT_SMARTRTL_LAND:
            nav.emit(StatusText("SmartRTL Unavailable, Using Land Mode", Severity.WARNING))
            nav.set_mode(Mode.LAND)
        elif action == ACT_TERMINATE:
            nav.disarm(force=True)
        elif action == ACT_AUTO_LAND_START:
            if not self._jump_to_landing():
                nav.emit(StatusText("Trying RTL Mode", Severity.WARNING))
                self._rtl_or_land()
        elif action == ACT_BRAKE_LAND:
            if not nav.set_mode(Mode.BRAKE):
                nav.emit(StatusText("Trying Land Mode", Severity.WARNING))
                nav.set_mode(Mode.LAND)

    def _rtl_or_land(self) -> None:
        if not self._nav.set_mode(Mode.RTL):
            self._nav.set_mode(Mode.LAND)

    def _jump_to_landing(self) -> bool:
        """AP_Mission::jump_to_landing_sequence: AUTO from the nearest DO_LAND_START."""
        nav = self._nav
        seq = nav.seq
        best, best_d = None, math.inf
        m = nav.ctx.m
        for i, it in enumerate(seq.items):
            if it.command != DO_LAND_START:
                continue
            j = i if it.has_position else seq.next_nav(i)
            p = seq.items[j] if j is not None else None
            if p is None or not p.has_position:
                continue
            d = math.hypot(p.x - m.x, p.y - m.y)
            if d < best_d:
                best, best_d = i, d
        if best is None or not nav.pos_ok:
            nav.emit(StatusText("Unable to start landing sequence", Severity.WARNING))
            return False
        nav.set_mode(Mode.AUTO, resume=False)
        seq.start(nav.ctx, best)
        nav.emit(StatusText("Landing sequence start", Severity.INFO))
        return True
