"""The paper's model: one equation, one pure function (dual-use kernels, see :mod:`formnav._kern`).

Vehicle (1), errors and target-reaching law (2)-(5), (12)-(14), virtual targets
(15)-(19), limit cycles (6)-(11), SFR (20)-(21), penalty (22)-(23), leader
targets and paths, formation shapes.  Imports only ``config``-free low layers.
"""
