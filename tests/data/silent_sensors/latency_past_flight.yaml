# The position fix arrives 5 s after it is sampled: never, in a 1 s flight.
name: latency_past_flight
timing:
  duration_s: 1.0
sensors:
  position:
    latency_s: 5.0
