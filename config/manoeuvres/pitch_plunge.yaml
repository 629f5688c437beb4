# Combined pitch-plunge: pitch leads plunge by 90 deg (the classic flutter-like motion).
/**:
  ros__parameters:
    manoeuvre:
      name: pitch_plunge
      description: pitch 3 deg and plunge 10 mm at 2 Hz, pitch leading by 90 deg
      kind: sine
      amplitude: [0.0, 0.0, 0.010, 0.0, 0.0524, 0.0]
      phase: [0.0, 0.0, 0.0, 0.0, 1.5708, 0.0]
      frequency: 2.0
      duration: 6.0
      fade: 1.0
