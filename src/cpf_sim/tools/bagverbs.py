"""placeholder"""
VERBS = []
