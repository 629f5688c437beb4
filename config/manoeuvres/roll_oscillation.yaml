# Forced oscillation in roll (roll damping C_lp).
/**:
  ros__parameters:
    manoeuvre:
      name: roll_oscillation
      description: forced roll oscillation, 4 deg at 2 Hz
      kind: sine
      amplitude: [0.0, 0.0, 0.0, 0.0698, 0.0, 0.0]
      frequency: 2.0
      duration: 6.0
      fade: 1.0
