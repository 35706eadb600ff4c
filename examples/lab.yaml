# A lab run on the real prototype: the seven RMDS drivers (six cable motors, then the screw
# motor) on the SocketCAN bus can0 at 1 Mbit/s, at their default addresses.
#   vdscsm lab --scenario examples/lab.yaml --log runs/r1         # start-up and online check only
#   vdscsm lab --scenario examples/lab.yaml --arm --log runs/r1   # ... and run lab.steps
# This needs the prototype on can0 (ip link set can0 up type can bitrate 1000000). Without
# it, add --dry-run (or --set 'hardware.bus=!SimulatedDrivers {}') to run these steps on
# simulated drivers.
# The encoders are incremental: the first step homes the arm (the screw to its closed
# stop, every cable to the pre-tension), with no payload hung.
hardware:
  bus: !CanDriver {interface: socketcan, channel: can0, bitrate: 1000000}
  drivers: []            # empty: group 0, numbers 1..7 (the 3m cables in model order, then the screw)
station:
  payload_kg: 0.0        # nothing hung at start-up, while the arm homes
lab:
  steps:
    - {home: true, duration_s: 2}
    # Drive the screw to 32 mm with 200 g hung and hold the arm horizontal (the operator is
    # told when to hang each mass), then 500 g, then bend the segments with 500 g.
    - {duration_s: 12, radius_m: [0.032], payload_kg: [0.2]}
    - {duration_s: 6, payload_kg: [0.5]}
    - {duration_s: 6, segment_targets_rad: [0.1, 0, -0.1, 0]}
