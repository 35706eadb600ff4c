"""Drake LeafSystems and diagrams of the arm (cable actuation, screw, springs, drives, the
station), and the prototype over CAN (the RMDS protocol, host, simulated drivers, the
hardware interface and its supervisor, lab logs).

Built on the model, ``vdscsm_drake``; never imported by it (only by its CLI).
"""
