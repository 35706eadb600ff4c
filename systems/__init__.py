"""Drake LeafSystems and diagrams of the arm (cable actuation, screw, springs, station).

Built on ``vdscsm_drake``; see the Drake-plant and hardware issues.
"""
