# Another arm: three segments (12 joint angles, 9 cables, 18 springs) at a 45 mm radius.
#   vdscsm fk --scenario examples/my-arm.yaml --q-deg 5,0,5,0,0,0,0,0,-5,0,-5,0
#   vdscsm params --scenario examples/my-arm.yaml   # every resolved value
# Only the keys given here change; `vdscsm params > my-arm.yaml` writes all of them, to edit.
chain:
  num_segments: 3
unit:
  radius_m: 0.045
