# The thesis measurements (chapter 4, sections IV-V), replicated on the rig or the simulation.
#   - single-actuator moves of psi_1 from theta = (30, 135) deg to (60, 135) deg and of psi_2
#     from (45, 150) deg to (45, 120) deg, through the middle of the workspace, the other actuator
#     locked;
#   - 1.6 G and 3.1 G balanced and unbalanced (3.1 G is about where the unbalanced build
#     saturates the 44.5 N load cells), 8 G balanced only;
#   - a frequency sweep of each actuator about the centre (45, 135) deg, balanced.
# Runs are executed grouped by build (balanced first), so the counter-masses are swapped once.
campaign: thesis
description: Super-B thesis campaign - shaking force/moment reduction and eigenfrequency sweeps
defaults:
  repetitions: 1
  settle_time: 0.5
  sample_rate: 1000.0
runs:
  - id: "dof{dof}-{peak_tip_accel_g}g-{build}"
    matrix:
      dof: [1, 2]
      build: [balanced, unbalanced]
      peak_tip_accel_g: [1.6, 3.1]
  - id: "dof{dof}-8.0g-balanced"
    matrix:
      dof: [1, 2]
    build: balanced
    peak_tip_accel_g: 8.0
  - id: "sweep-dof{dof}-balanced"
    matrix:
      dof: [1, 2]
    kind: sweep
    build: balanced
    settle_time: 0.3
    chirp: {f0_hz: 10.0, f1_hz: 200.0, duration_s: 4.0, amplitude_rad: 1.0e-4}
