# The paper's Fig. 6 inputs: sinusoidal curves of all six pose coordinates (amplitudes are ours).
/**:
  ros__parameters:
    manoeuvre:
      name: fig6_sines
      description: all six DOF at 1 Hz, 20 mm and 3 deg, phases spread
      kind: sine
      amplitude: [0.02, 0.02, 0.02, 0.0524, 0.0524, 0.0524]
      phase: [0.0, 1.0472, 2.0944, 3.1416, 4.1888, 5.2360]
      frequency: 1.0
      duration: 6.0
      fade: 1.0
