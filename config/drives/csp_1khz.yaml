# The loops where a rig's servo drives put them (CiA 402 cyclic synchronous position at a 1 kHz bus cycle):
# the drives close position and speed at the 4 kHz servo rate on a position setpoint with velocity and force
# offsets, extrapolated between bus cycles; the controller supervises. Give it after config/platform.yaml:
#   stewart-lm sim --params-file config/drives/csp_1khz.yaml   (docs/model.md, "Drive modes and the exchange rate")
/**:
  ros__parameters:
    control:
      drive_mode: csp
      exchange_rate: 1000.0   # [Hz] the bus cycle; servo_rate / exchange_rate must be whole
