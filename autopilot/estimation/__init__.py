"""Estimation in one place (issue 14): the cross-track EKF of Eq. 5 (ekf.py, for the
guidance), the airframe dead reckoning while the position is lost (dead_reckoning.py,
for the flight stack), the IMU's derived figures and vibration (imu.py) and the IMU
integration that bridges a lost position on the sim link (inertial.py)."""
