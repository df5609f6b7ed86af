# A --params file saved as Latin-1: 0xb2 is a superscript two there.
filter: ekf
q: [1.0e-4, 1.0e-4, 1.0e-4, 1.0e-4, 1.0e-4, 1.0e-4]  # m²
r: [0.01, 0.01]
