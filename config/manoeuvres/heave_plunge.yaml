# Plunge (heave) oscillation: angle-of-attack change without pitch (C_L_alpha_dot).
/**:
  ros__parameters:
    manoeuvre:
      name: heave_plunge
      description: plunge oscillation, 15 mm at 3 Hz
      kind: sine
      amplitude: [0.0, 0.0, 0.015, 0.0, 0.0, 0.0]
      frequency: 3.0
      duration: 5.0
      fade: 1.0
