"""The digital twins: the 24 m AWP (:mod:`sim.awp`) and the thesis test bed (:mod:`sim.fbtb`).

``sim`` knows nothing of viser or CAN, and never reads a machine file's ``controller`` section.
"""
