# A --params file giving q twice: the first would be dropped silently.
filter: ekf
q: [1.0e-4, 1.0e-4, 1.0e-4, 1.0e-4, 1.0e-4, 1.0e-4]
r: [0.01, 0.01]
q: [1.0e-2, 1.0e-2, 1.0e-2, 1.0e-2, 1.0e-2, 1.0e-2]
