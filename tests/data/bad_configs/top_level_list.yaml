# The top level must be a mapping of keys, not a list.
- name: hover
- timing:
    duration_s: 5.0
