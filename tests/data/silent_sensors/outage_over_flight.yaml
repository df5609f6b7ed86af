# The GNSS receiver is out for the whole flight.
name: outage_over_flight
timing:
  duration_s: 1.0
sensors:
  preset: px4_like
  gnss:
    outages_s: [[0.0, 100.0]]
