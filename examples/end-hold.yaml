# A simulated run in the end-position mode: hold the end 100 mm above the arm's axis,
# x 20 mm short of the full reach, with the default 200 g hung at it (station.payload_kg).
#   vdscsm simulate --scenario examples/end-hold.yaml
# The controller's feedforward is the least-tension pose that holds the end there under
# the estimated payload (statics IK); an integral of the end error does the rest.
station:
  control_target: end_position             # hold the end point, not the segment bends
simulation:
  duration_s: 4.0                          # simulated time [s]
  end_target_m: [0.63, 0.0, 0.1]           # [x, y, z] in the arm frame [m]
