# Arm length written in centimetres where the key says metres.
vehicle:
  arm_length_m: 20
