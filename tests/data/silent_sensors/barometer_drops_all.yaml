# The barometer loses every reading.
name: barometer_drops_all
timing:
  duration_s: 1.0
sensors:
  preset: px4_like
  barometer:
    dropout_probability: 1.0
