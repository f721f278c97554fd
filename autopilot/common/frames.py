"""The one place where frames are converted (docs/contract.md §3), and the earth model.

- ENU (x East, y North, z Up): the paper, scenario files, the plant, the flight stack.
- NED (x North, y East, z Down): MAVLink local frame.
- WGS-84 lat/lon: azimuthal equidistant projection about the origin with a spherical
  earth of radius 6 371 000 m, as PX4's map_projection.
"""
from __future__ import annotations

import math

EARTH_RADIUS_M = 6371000.0
GRAVITY_MPS2 = 9.81          # the autopilot's model of g (the simulator has its own, in its vehicle file)


def enu_to_ned(x_east: float, y_north: float, z_up: float):
    return y_north, x_east, -z_up


def ned_to_enu(x_north: float, y_east: float, z_down: float):
    return y_east, x_north, -z_down


def yaw_enu_to_ned(psi_enu: float) -> float:
    """Paper's yaw (CCW from East) -> MAVLink yaw (CW from North), wrapped to (-pi, pi]."""
    return wrap_pi(math.pi / 2.0 - psi_enu)


def yaw_ned_to_enu(yaw_ned: float) -> float:
    return wrap_pi(math.pi / 2.0 - yaw_ned)


def heading_ned_to_enu(fwd: float, right: float, down: float, psi_enu: float):
    """A vector in MAVLink's BODY_NED / BODY_OFFSET_NED frames as ArduCopter reads them
    (x forward, y right, z down, rotated by the heading only) -> ENU (x East, y North,
    z Up), for a vehicle whose heading is psi_enu (the paper's psi)."""
    c, s = math.cos(psi_enu), math.sin(psi_enu)
    return fwd * c + right * s, fwd * s - right * c, -down


def tilt_accel_enu(phi: float, theta: float, psi: float):
    """The horizontal acceleration (ENU, m/s^2) that the tilt phi/theta/psi (Eq. 1)
    gives at the thrust that holds the height (u = m g / (cos theta cos phi)): the
    thrust direction of Eq. 1 scaled by g / (cos theta cos phi)."""
    sps, cps = math.sin(psi), math.cos(psi)
    sph, cph = math.sin(phi), math.cos(phi)
    sth, cth = math.sin(theta), math.cos(theta)
    k = GRAVITY_MPS2 / max(cth * cph, 0.2)
    return (sps * sph + cps * sth * cph) * k, (sps * sth * cph - cps * sph) * k


def wrap_pi(a: float) -> float:
    """Wrap an angle to (-pi, pi]."""
    a = math.fmod(a + math.pi, 2.0 * math.pi)
    if a <= 0.0:
        a += 2.0 * math.pi
    return a - math.pi


class GeoOrigin:
    """Azimuthal equidistant projection about (lat0, lon0)."""

    def __init__(self, lat_deg: float, lon_deg: float, alt_m: float = 0.0):
        self.lat_deg = lat_deg
        self.lon_deg = lon_deg
        self.alt_m = alt_m
        self._lat0 = math.radians(lat_deg)
        self._lon0 = math.radians(lon_deg)
        self._sin0 = math.sin(self._lat0)
        self._cos0 = math.cos(self._lat0)

    def to_enu(self, lat_deg: float, lon_deg: float):
        """lat/lon -> (x_east, y_north) in metres."""
        lat = math.radians(lat_deg)
        lon = math.radians(lon_deg)
        sin_lat, cos_lat = math.sin(lat), math.cos(lat)
        cos_dlon = math.cos(lon - self._lon0)
        arg = self._sin0 * sin_lat + self._cos0 * cos_lat * cos_dlon
        arg = max(-1.0, min(1.0, arg))
        c = math.acos(arg)
        k = c / math.sin(c) if abs(c) > 1e-12 else 1.0
        north = k * (self._cos0 * sin_lat - self._sin0 * cos_lat * cos_dlon) * EARTH_RADIUS_M
        east = k * cos_lat * math.sin(lon - self._lon0) * EARTH_RADIUS_M
        return east, north

    def to_latlon(self, x_east: float, y_north: float):
        """(x_east, y_north) in metres -> (lat_deg, lon_deg)."""
        xr = y_north / EARTH_RADIUS_M
        yr = x_east / EARTH_RADIUS_M
        c = math.hypot(xr, yr)
        if c < 1e-15:
            return self.lat_deg, self.lon_deg
        sin_c, cos_c = math.sin(c), math.cos(c)
        lat = math.asin(cos_c * self._sin0 + xr * sin_c * self._cos0 / c)
        lon = self._lon0 + math.atan2(yr * sin_c, c * self._cos0 * cos_c - xr * self._sin0 * sin_c)
        return math.degrees(lat), math.degrees(lon)


def attitude_enu_to_ned(phi: float, theta: float, psi: float):
    """The paper's (phi, theta, psi) -> MAVLink (roll, pitch, yaw).

    Eq. 1: theta > 0 accelerates along the heading, i.e. nose down, so MAVLink pitch
    is -theta; phi > 0 accelerates to the right, as MAVLink roll; yaw as above."""
    return phi, -theta, yaw_enu_to_ned(psi)


def attitude_ned_to_enu(roll: float, pitch: float, yaw: float):
    return roll, -pitch, yaw_ned_to_enu(yaw)


def rates_enu_to_ned(phi_rate: float, theta_rate: float, psi_rate: float):
    """Euler-angle rates of Eq. 1 -> MAVLink roll/pitch/yaw speeds (same signs as above)."""
    return phi_rate, -theta_rate, -psi_rate


def rates_ned_to_enu(roll_rate: float, pitch_rate: float, yaw_rate: float):
    return roll_rate, -pitch_rate, -yaw_rate


# -- body frame (IMU) and the atmosphere -------------------------------------------------
# The paper's attitude is R = Rz(psi) Ry(theta) Rx(phi), body (x forward, y left, z up)
# to ENU; MAVLink's body frame is FRD (x forward, y right, z down): y and z flip.
def enu_to_body_frd(phi: float, theta: float, psi: float, e: float, n: float, u: float):
    """An ENU vector (e.g. specific force) in the body frame FRD of attitude (phi, theta, psi)."""
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    cp, sp = math.cos(psi), math.sin(psi)
    # R^T (e, n, u), then FLU -> FRD
    bx = cp * ct * e + sp * ct * n - st * u
    by = (cp * st * sf - sp * cf) * e + (sp * st * sf + cp * cf) * n + ct * sf * u
    bz = (cp * st * cf + sp * sf) * e + (sp * st * cf - cp * sf) * n + ct * cf * u
    return bx, -by, -bz


def body_frd_to_enu(phi: float, theta: float, psi: float, x: float, y: float, z: float):
    """A body-frame FRD vector in ENU (the inverse of enu_to_body_frd)."""
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    cp, sp = math.cos(psi), math.sin(psi)
    y, z = -y, -z          # FRD -> FLU, then R (x, y, z)
    e = cp * ct * x + (cp * st * sf - sp * cf) * y + (cp * st * cf + sp * sf) * z
    n = sp * ct * x + (sp * st * sf + cp * cf) * y + (sp * st * cf - cp * sf) * z
    u = -st * x + ct * sf * y + ct * cf * z
    return e, n, u


def euler_rates_to_body_frd(phi: float, theta: float, phi_rate: float, theta_rate: float, psi_rate: float):
    """The Euler-angle rates of Eq. 1 -> body angular rates (p, q, r) about FRD, as a
    gyro measures them (ZYX kinematics: p = phi' - psi' sin(theta), ...)."""
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    p = phi_rate - psi_rate * st
    q = theta_rate * cf + psi_rate * ct * sf
    r = -theta_rate * sf + psi_rate * ct * cf
    return p, -q, -r


def imu_body_frd(phi: float, theta: float, psi: float, fe: float, fn: float, fu: float,
                 phi_rate: float, theta_rate: float, psi_rate: float):
    """enu_to_body_frd of (fe, fn, fu) and euler_rates_to_body_frd together (one set of
    sines and cosines, for the simulator's IMU at every step) -> (fx, fy, fz, p, q, r)."""
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    cp, sp = math.cos(psi), math.sin(psi)
    along = cp * fe + sp * fn            # R^T as yaw, then pitch, then roll
    across = cp * fn - sp * fe
    w = st * along + ct * fu
    pc = psi_rate * ct
    return (ct * along - st * fu, -(sf * w + cf * across), sf * across - cf * w,
            phi_rate - psi_rate * st, -(theta_rate * cf + pc * sf), theta_rate * sf - pc * cf)


ISA_P0_PA = 101325.0
ISA_T0_C = 15.0
ISA_LAPSE_K_PER_M = 0.0065


def isa_pressure_pa(alt_amsl_m: float) -> float:
    """Static pressure of the ICAO standard atmosphere (troposphere, below 11 km)."""
    return ISA_P0_PA * (1.0 - 2.25577e-5 * alt_amsl_m) ** 5.25588


def isa_temperature_c(alt_amsl_m: float) -> float:
    return ISA_T0_C - ISA_LAPSE_K_PER_M * alt_amsl_m


def isa_altitude_m(pressure_pa: float) -> float:
    """The pressure altitude (AMSL m) of a static pressure (inverse of isa_pressure_pa)."""
    return (1.0 - (pressure_pa / ISA_P0_PA) ** (1.0 / 5.25588)) / 2.25577e-5


def sector_bearing_enu(angle_deg, psi_enu: float, body_frd: bool = True):
    """A proximity sector's angle (OBSTACLE_DISTANCE: degrees, positive clockwise; from
    the nose in MAV_FRAME_BODY_FRD, from north otherwise) -> its bearing in ENU (rad,
    counter-clockwise from east, in [-pi, pi)). psi_enu: the vehicle's heading (Eq. 1).
    angle_deg may be a numpy array (a whole scan at once)."""
    b = (psi_enu if body_frd else 0.5 * math.pi) - angle_deg * (math.pi / 180.0)
    return (b + math.pi) % (2.0 * math.pi) - math.pi


def bearing_enu_to_frd_deg(bearing_enu: float, psi_enu: float) -> float:
    """An ENU bearing (rad) -> its angle from the nose, clockwise (degrees, 0..360): the
    inverse of sector_bearing_enu in the body frame."""
    return math.degrees(psi_enu - bearing_enu) % 360.0
