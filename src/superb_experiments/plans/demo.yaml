# A short variant of thesis.yaml for `make demo` and tests: the same poses and accelerations
# (1.6 G balanced and unbalanced on both DoF, 8 G balanced on DoF 2) and short sweeps.
campaign: demo
description: Short Super-B demo campaign (subset of thesis.yaml)
defaults:
  repetitions: 1
  settle_time: 0.3
  sample_rate: 1000.0
runs:
  - id: "dof{dof}-{peak_tip_accel_g}g-{build}"
    matrix:
      dof: [1, 2]
      build: [balanced, unbalanced]
      peak_tip_accel_g: [1.6]
  - id: dof2-8.0g-balanced
    dof: 2
    build: balanced
    peak_tip_accel_g: 8.0
  - id: "sweep-dof{dof}-balanced"
    matrix:
      dof: [1, 2]
    kind: sweep
    build: balanced
    settle_time: 0.2
    chirp: {f0_hz: 10.0, f1_hz: 200.0, duration_s: 2.0, amplitude_rad: 1.0e-4}
