# A pitch inertia MuJoCo refuses to compile (the body's principal inertias must obey the triangle inequality).
vehicle:
  pitch_inertia_kgm2: 1.0e-300
