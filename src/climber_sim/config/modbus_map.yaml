# Modbus TCP register map of one 4-leg climbing robot (docs/hardware.md).
#
# Wiring it assumes: one valve terminal and its I/O modules behind one Modbus TCP coupler (unit 1).
# Each leg has two double-acting cylinders on 5/3 closed-centre valves with two solenoids each
# (both off = the cylinder holds where it is), a vacuum ejector on its own solenoid, four end-stop
# sensors (reed switches), and a vacuum sensor under the foot (0-100 kPa below ambient, 0.01 kPa
# per count). A laser distance sensor gives the body's position up the wall (1 mm per count).
#
#   coils 5i..5i+4       leg i's lift raise, lift lower, swing forward, swing back, vacuum
#   discrete inputs 4i.. leg i's lift upper, lift lower, swing front, swing back end stops
#   input register i     leg i's foot pressure; input register 4: distance
#
# Leg order is the project's: L1, R1, L2, R2 (front-left, front-right, rear-left, rear-right).
unit: 1
legs:
  L1:
    coils: {lift_raise: 0, lift_lower: 1, swing_forward: 2, swing_back: 3, vacuum: 4}
    inputs: {lift_up: 0, lift_down: 1, swing_front: 2, swing_back: 3}
    pressure: 0
  R1:
    coils: {lift_raise: 5, lift_lower: 6, swing_forward: 7, swing_back: 8, vacuum: 9}
    inputs: {lift_up: 4, lift_down: 5, swing_front: 6, swing_back: 7}
    pressure: 1
  L2:
    coils: {lift_raise: 10, lift_lower: 11, swing_forward: 12, swing_back: 13, vacuum: 14}
    inputs: {lift_up: 8, lift_down: 9, swing_front: 10, swing_back: 11}
    pressure: 2
  R2:
    coils: {lift_raise: 15, lift_lower: 16, swing_forward: 17, swing_back: 18, vacuum: 19}
    inputs: {lift_up: 12, lift_down: 13, swing_front: 14, swing_back: 15}
    pressure: 3
pressure:
  scale: 0.01         # kPa below ambient per count
  offset: 0.0
  range: [0.0, 95.0]  # a reading outside this is a sensor fault: the run stops
  seal_kpa: 20.0      # at or above this the foot counts as sealed
distance:
  register: 4
  scale: 0.001        # metres per count
  offset: 0.0
  range: [0.0, 60.0]  # the wall; a reading outside it stops the run
timing:
  lift_s: 0.8         # a lift cylinder must reach its end stop within this, else the run stops
  swing_s: 0.8        # the same for a swing cylinder
  seal_s: 0.5         # a lowered foot that has not reached seal_kpa by then is not sealed
  poll_s: 0.002       # pause between two reads while waiting for end stops
  home_tries: 3       # lowerings per foot at home before it counts as a fault
