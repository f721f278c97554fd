"""The world around the vehicle: obstacles and the collision test (obstacles), the sensors,
IMU and wind (sensors)."""
