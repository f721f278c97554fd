"""Vehicle parameters: one YAML file per vehicle (the paper's Eq. 1-3 symbols)."""
from __future__ import annotations

from dataclasses import MISSING, dataclass, fields
from importlib import resources
from pathlib import Path

import yaml


@dataclass(frozen=True)
class VehicleParams:
    name: str
    m_kg: float
    g_mps2: float
    L_m: float
    Ix_kgm2: float
    Iy_kgm2: float
    Iz_kgm2: float
    K1: float
    K2: float
    K3: float
    K4: float
    K5: float
    K6: float
    Cm_m: float
    Km_N: float
    wm_radps: float
    uc_max: float
    # battery and power model (docs/paper.md §7); defaults for vehicle files without them
    batt_cells: int = 3
    batt_capacity_mah: float = 5000.0
    batt_r_cell_ohm: float = 0.010
    rotor_radius_m: float = 0.127
    rotor_fm: float = 0.6
    motor_eff: float = 0.75
    avionics_w: float = 5.0
    air_density_kgpm3: float = 1.225
    # the horizontal scanning rangefinder (uqh_sitl/world/rangefinder.py, issue 16)
    prx_range_m: float = 30.0
    prx_rate_hz: float = 10.0
    prx_sectors: int = 72
    prx_increment_deg: float = 5.0
    prx_min_m: float = 0.2
    prx_noise_m: float = 0.05
    prx_dropout: float = 0.01
    prx_subrays: int = 5

    @property
    def hover_uc(self) -> float:
        """PWM command per rotor that holds hover: m g / (4 Km)."""
        return self.m_kg * self.g_mps2 / (4.0 * self.Km_N)

    @property
    def thrust_max_N(self) -> float:
        """Largest thrust of one rotor, Km * uc_max."""
        return self.Km_N * self.uc_max


DEFAULT_VEHICLE = "qball_x4"


def load_vehicle(path: str | Path | None = None) -> VehicleParams:
    """Read a vehicle YAML; None means the bundled Qball-X4."""
    if path is None:
        text = resources.files("uqh_sitl.model").joinpath(f"vehicles/{DEFAULT_VEHICLE}.yaml").read_text()
    else:
        text = Path(path).read_text()
    data = yaml.safe_load(text)
    names = {f.name for f in fields(VehicleParams)}
    required = {f.name for f in fields(VehicleParams) if f.default is MISSING}
    unknown = set(data) - names
    missing = required - set(data)
    if unknown or missing:
        raise ValueError(f"vehicle file: unknown keys {sorted(unknown)}, missing keys {sorted(missing)}")
    kinds = {f.name: f.type for f in fields(VehicleParams)}
    return VehicleParams(**{k: (v if k == "name" else int(v) if kinds[k] == "int" else float(v))
                            for k, v in data.items()})


def mix(u1: float, u2: float, u3: float, u4: float, L: float, Cm: float):
    """Eq. 2: rotor thrusts -> (uz, u_theta, u_phi, u_psi)."""
    return (u1 + u2 + u3 + u4, L * (u1 - u2), L * (u3 - u4), Cm * (u1 + u2 - u3 - u4))
