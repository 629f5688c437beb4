# Multi-sine in pitch: several frequencies at once (Schroeder phases) for system identification.
/**:
  ros__parameters:
    manoeuvre:
      name: multisine
      description: pitch multi-sine 0.5-7 Hz, 6 deg total amplitude
      kind: multisine
      amplitude: [0.0, 0.0, 0.0, 0.0, 0.1047, 0.0]
      frequencies: [0.5, 1.1, 2.3, 3.7, 5.3, 7.1]
      duration: 10.0
      fade: 1.0
