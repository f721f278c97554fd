"""The simulated flight battery (docs/paper.md §7): a LiPo pack whose terminal voltage
and consumed charge follow the electrical power the rotors need.

    P      = sum_i T_i^1.5 / (FM * eta * sqrt(2 rho A)) + P_avionics     (momentum theory)
    E      = n_cells * OCV(SoC)                                          (resting voltage)
    I      : P = (E - I R) I, the smaller root       V = E - I R         (sag under load)
    charge : consumed += drain * I dt,  SoC = SoC_0 - consumed / capacity

The plant integrates sum_i T_i^1.5 over its 1 kHz steps (`Plant.rotor_work`); the pack
is updated every 100 ms of sim time (when the simulator reports it) with the mean power
of the interval, and the current for that power is the interval's current, so the
consumed charge is exactly the sum of I * dt over the intervals. `drain` > 1 empties the
pack that many times faster than the current draws it, for short failsafe tests.
"""
from __future__ import annotations

import math

from autopilot.common.messages import BatteryState

# resting (open-circuit) voltage of one LiPo cell against state of charge, %: the usual
# hobby LiPo chart (4.20 V full, 3.7 V nominal) [decision, docs/paper.md §7]
OCV_TABLE = ((0.0, 3.27), (5.0, 3.61), (10.0, 3.69), (20.0, 3.73), (30.0, 3.77), (40.0, 3.80),
             (50.0, 3.84), (60.0, 3.87), (70.0, 3.95), (80.0, 4.02), (90.0, 4.11), (100.0, 4.20))


def cell_ocv_v(soc_pct: float) -> float:
    """Resting voltage of one cell at a state of charge (linear between table rows,
    clamped to the table's ends)."""
    if soc_pct <= 0.0:
        return OCV_TABLE[0][1]
    for (s0, v0), (s1, v1) in zip(OCV_TABLE, OCV_TABLE[1:]):
        if soc_pct <= s1:
            return v0 + (v1 - v0) * (soc_pct - s0) / (s1 - s0)
    return OCV_TABLE[-1][1]


def rotor_power_w(thrust_n: float, rho: float, radius_m: float, fm: float, eff: float) -> float:
    """Electrical power of one rotor producing thrust_n in hover: the ideal induced power
    of momentum theory, T^1.5 / sqrt(2 rho A), over the figure of merit and the motor
    and ESC efficiency."""
    if thrust_n <= 0.0:
        return 0.0
    area = math.pi * radius_m * radius_m
    return thrust_n ** 1.5 / (fm * eff * math.sqrt(2.0 * rho * area))


def load_current_a(power_w: float, emf_v: float, r_ohm: float) -> float:
    """Current that delivers power_w at the terminals of a source emf_v with internal
    resistance r_ohm: the smaller root of R I^2 - E I + P = 0 (the source's maximum,
    E / 2R, when it cannot deliver that much)."""
    if r_ohm <= 0.0:
        return power_w / emf_v
    disc = emf_v * emf_v - 4.0 * r_ohm * power_w
    if disc <= 0.0:
        return emf_v / (2.0 * r_ohm)
    return (emf_v - math.sqrt(disc)) / (2.0 * r_ohm)


class Battery:
    def __init__(self, vehicle, charge_pct: float = 100.0, drain: float = 1.0):
        v = vehicle
        self.cells = int(v.batt_cells)
        self.capacity_mah = float(v.batt_capacity_mah)
        self.r_ohm = self.cells * float(v.batt_r_cell_ohm)
        self.avionics_w = float(v.avionics_w)
        self._k = 1.0 / (v.rotor_fm * v.motor_eff * math.sqrt(2.0 * v.air_density_kgpm3 * math.pi *
                                                              v.rotor_radius_m ** 2))
        self.charge0_pct = float(charge_pct)
        self.drain = float(drain)
        self.consumed_mah = 0.0       # drain * integral of I dt
        self.energy_j = 0.0           # drain * integral of V I dt
        self.current_a = 0.0
        self.voltage_v = self.cells * cell_ocv_v(self.charge0_pct)
        self._t = None

    def soc_pct(self) -> float:
        return max(0.0, self.charge0_pct - 100.0 * self.consumed_mah / self.capacity_mah)

    def power_w(self, thrusts) -> float:
        """Electrical power for the four rotor thrusts (N): rotor_power_w summed, plus
        the avionics."""
        return self.avionics_w + self._k * sum(t * math.sqrt(t) for t in thrusts if t > 0.0)

    def mean_power_w(self, rotor_work: float, dt_s: float) -> float:
        """Mean electrical power over an interval in which the plant's rotor_work
        (integral of sum_i T_i^1.5 dt) grew by rotor_work."""
        return self.avionics_w + self._k * rotor_work / dt_s

    def update(self, t_s: float, power_w: float) -> BatteryState:
        """The pack at sim time t_s after delivering power_w since the last update (the
        first update only sets the load): the current for that power at the resting
        voltage of the state of charge at the interval's start, the charge it took,
        and the terminal voltage under that current."""
        emf = self.cells * cell_ocv_v(self.soc_pct())
        i = load_current_a(power_w, emf, self.r_ohm)
        v = emf - i * self.r_ohm
        if self._t is not None and t_s > self._t:
            dt = t_s - self._t
            self.consumed_mah += self.drain * i * dt / 3.6
            self.energy_j += self.drain * v * i * dt
        self._t = t_s
        self.current_a = i
        self.voltage_v = v
        return BatteryState(t_s, v, i, self.consumed_mah, int(math.floor(self.soc_pct() + 0.5)))
