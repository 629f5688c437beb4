# Free flight in plunge (free_flight node, docs/model.md "Free flight"): the pitch held, the heave freed; the model
# trimmed at home and released level, sinking at 5 cm/s; the measured air damps it (its plunge subsidence). Fly it with
#   stewart-lm run free_flight_plunge --aero config/aero/generic_transport.yaml
/**:
  ros__parameters:
    manoeuvre:
      name: free_flight_plunge
      description: plunge freed (the pitch held), released level sinking at 5 cm/s, 2 s of free flight
      kind: free_flight
      freed: plunge           # pitch | roll | yaw | plunge
      release: [0.0, 0.05]    # [m, m/s] (body z, down): level, sinking at 5 cm/s
      trim: 0.5               # [s] at home, the trim loads averaged
      approach: 1.0           # [s] to the release attitude (a quintic: at the release rate, no acceleration)
      settle: 0.25            # [s] held there (on at the release rate)
      duration: 2.0           # [s] of free flight
      inertia_scale: 1.0      # the emulated aircraft's mass over the model's
      compensation: true      # the setpoints predicted over the loop's delay
      hold: 0.25              # [s] held at the end (or at a capture by the envelope guard)
      home_time: 1.0          # [s] then home (raised cosine)
      centre: [0.0, 0.0, 0.35]  # [m] platform frame: the model's moment reference
