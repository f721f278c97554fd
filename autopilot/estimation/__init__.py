"""Estimation in one place (issue 14): the IMU's derived figures and vibration (imu.py),
the IMU integration that bridges a lost position on the sim link (inertial.py). The
cross-track EKF of Eq. 5 stays in guidance/ekf.py and the airframe dead reckoning in
navigation/dead_reckoning.py (see docs/notes/h-endpoint14.md)."""
