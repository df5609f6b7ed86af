# An IMU that would read once in 1e30 s: below the rate bound (fewer than one reading in the longest flight).
sensors:
  preset: px4_like
  imu:
    rate_hz: 1.0e-30
