# Forced oscillation in yaw (yaw damping C_nr).
/**:
  ros__parameters:
    manoeuvre:
      name: yaw_oscillation
      description: forced yaw oscillation, 4 deg at 2 Hz
      kind: sine
      amplitude: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0698]
      frequency: 2.0
      duration: 6.0
      fade: 1.0
