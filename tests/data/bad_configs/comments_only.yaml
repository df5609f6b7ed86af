# A file with nothing but comments holds no configuration: it would silently run every default.
#name: hover
