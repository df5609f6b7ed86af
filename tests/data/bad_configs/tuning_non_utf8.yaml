# GA settings saved as Latin-1: 0xe9 is an e with an acute accent there.
population: 20  # taille de la génération
