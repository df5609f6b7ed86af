# YAML reads .nan as a float; a NaN initial height would poison every state.
initial_state:
  h: .nan
