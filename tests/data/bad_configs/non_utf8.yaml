# Latin-1 text, not UTF-8: the byte after "Temp" is 0xe9 (é in Latin-1).
name: température
