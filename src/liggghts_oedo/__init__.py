"""liggghts-oedo: oedometer tests of granular specimens with LIGGGHTS.

Data flows one way: case -> decks -> run -> parsed tables -> analysis ->
comparison -> calibration -> diagnosis.
"""
__version__ = "0.1.0"
