"""Reading IMU logger SD-card dumps: decoding, fault reports, clock alignment and orientation."""
