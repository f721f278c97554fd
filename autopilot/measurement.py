"""What the flight stack receives every exchange step (ENU, the paper's angles)."""
from __future__ import annotations


class Measurement:
    """Position (m), velocity (m/s), Euler angles phi/theta/psi of Eq. 1 (rad) and their
    rates (rad/s), all ENU; t is sim time (s)."""

    __slots__ = ("t", "x", "y", "z", "vx", "vy", "vz", "phi", "theta", "psi",
                 "phi_rate", "theta_rate", "psi_rate")

    def __init__(self, t=0.0, x=0.0, y=0.0, z=0.0, vx=0.0, vy=0.0, vz=0.0, phi=0.0,
                 theta=0.0, psi=0.0, phi_rate=0.0, theta_rate=0.0, psi_rate=0.0):
        self.t = t
        self.x, self.y, self.z = x, y, z
        self.vx, self.vy, self.vz = vx, vy, vz
        self.phi, self.theta, self.psi = phi, theta, psi
        self.phi_rate, self.theta_rate, self.psi_rate = phi_rate, theta_rate, psi_rate
