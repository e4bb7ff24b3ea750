"""Robot dynamics in spatial notation and the adaptive control blocks.

Empty for now: the Slotine-Li recursion (issue 4), minimal parametrization
(issue 6), Cartesian control (issue 7) and impedance control (issue 8) land
here. ``controllers`` may import ``cosim``; never the reverse.
"""
