"""climber_sim: the pure numpy model of the pneumatic wall-climbing robot and its rules, the
simulator node and the hardware bridge (Modbus driver, rig) behind the same contract, and the
PettingZoo / Gymnasium envs (``climber_sim.envs``)."""
