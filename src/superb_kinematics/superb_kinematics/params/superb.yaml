# Super-B parameter set: thesis chapter 4, Table I (SI units).
# Frames, angles and sign conventions: docs/model.md.
name: superb
description: Super-B prototype, chapter 4 Table I
cim:
  # theta1* = theta1 + 270 deg, theta2* = theta2 + 90 deg (eq. 2)
  counter_angle_offsets_deg: [270.0, 90.0]
  beams:
    beam_1:  {length_m: 0.300, com_p_m: 0.15376, com_q_m: 0.0, mass_kg: 0.69594, inertia_kgm2: 0.0057666176}
    beam_2:  {length_m: 0.300, com_p_m: 0.14469, com_q_m: 0.0, mass_kg: 0.78104, inertia_kgm2: 0.0064139761}
    beam_3:  {length_m: 0.300, com_p_m: 0.08888, com_q_m: 0.0, mass_kg: 0.10218, inertia_kgm2: 0.0012285762}
    beam_4:  {length_m: 0.300, com_p_m: 0.11093, com_q_m: 0.0, mass_kg: 0.10731, inertia_kgm2: 0.0020132935}
    beam_1s: {length_m: 0.100, com_p_m: 0.06319, com_q_m: 0.0, mass_kg: 0.35844, inertia_kgm2: 0.0003699159}
    beam_2s: {length_m: 0.100, com_p_m: 0.06308, com_q_m: 0.0, mass_kg: 0.32316, inertia_kgm2: 0.0003437013}
    beam_3s: {length_m: 0.100, com_p_m: 0.05531, com_q_m: 0.0, mass_kg: 0.54613, inertia_kgm2: 0.0006775521}
    beam_4s: {length_m: 0.100, com_p_m: 0.06253, com_q_m: 0.0, mass_kg: 0.70281, inertia_kgm2: 0.0009680726}
# End-effector payload: point mass at the end-effector joint, carried by beam 3 (p_p = L3).
payload: {mass_kg: 0.01244, inertia_kgm2: 0.0000001503, com_p_m: 0.300}
four_bars:
  dof1:
    l1_m: 0.155
    l2_m: 0.450
    l3_m: 0.155
    l4_m: 0.450
    ground_angle_deg: null        # null: eq. 19 with the centre angle below (65.15 deg)
    ground_angle_centre_deg: 45.0
    link1:   {com_m: 0.07281, mass_kg: 0.56149, inertia_kgm2: 0.0021473852}
    coupler: {com_m: 0.22386, mass_kg: 1.57566, inertia_kgm2: 0.0319837846}
    link3:   {com_m: 0.01626, mass_kg: 2.28642, inertia_kgm2: 0.0184049301}
  dof2:
    l1_m: 0.155
    l2_m: 0.450
    l3_m: 0.155
    l4_m: 0.450
    ground_angle_deg: null
    ground_angle_centre_deg: 45.0
    link1:   {com_m: 0.08459, mass_kg: 0.49412, inertia_kgm2: 0.0016473731}
    coupler: {com_m: 0.22388, mass_kg: 1.58620, inertia_kgm2: 0.0319564449}
    link3:   {com_m: 0.01629, mass_kg: 2.29083, inertia_kgm2: 0.0185019230}
# Four-bar counter-masses. "printed" is Table I as printed; "corrected" swaps the m*/I* values
# of rows p*_3th1 and p*_2th2 (docs/model.md, errata), the only reading that is force balanced.
counter_masses:
  corrected:
    dof1:
      coupler: {position_m: 0.319, mass_kg: 0.70504, inertia_kgm2: 0.0017802812}
      link3:   {position_m: 0.109, mass_kg: 1.48427, inertia_kgm2: 0.0046212003}
    dof2:
      coupler: {position_m: 0.312, mass_kg: 0.72514, inertia_kgm2: 0.0029795983}
      link3:   {position_m: 0.110, mass_kg: 1.48117, inertia_kgm2: 0.0051546398}
  printed:
    dof1:
      coupler: {position_m: 0.319, mass_kg: 0.70504, inertia_kgm2: 0.0017802812}
      link3:   {position_m: 0.109, mass_kg: 0.72514, inertia_kgm2: 0.0029795983}
    dof2:
      coupler: {position_m: 0.312, mass_kg: 1.48427, inertia_kgm2: 0.0046212003}
      link3:   {position_m: 0.110, mass_kg: 1.48117, inertia_kgm2: 0.0051546398}
actuators:
  rotor_inertia_kgm2: 0.00336     # ETEL RTMBi140-100, turns with link 3
  torque_limit_nm: 131.0
  velocity_limit_rad_s: 30.0      # assumption (not in the thesis): about 290 rpm
# Joint friction at each actuator: tau_f = viscous * qd + coulomb * tanh(qd / smoothing).
# Small assumed defaults (polymer bearings, direct drive); not identified on the rig.
friction:
  viscous_nms_per_rad: 0.01
  coulomb_nm: 0.1
  smoothing_rad_s: 0.01
limits:
  theta1_deg: [20.0, 70.0]
  theta2_deg: [110.0, 160.0]
  min_singularity_margin: 0.2     # smallest allowed |sin(transmission angle)| of a four-bar
load_cells:
  # One cell along y, two along x at +-x_cell_offset_m (in y) from the reference point.
  x_cell_offset_m: 0.13
  reference_point_m: null         # null: the mechanism's centre of mass (eq. 25 frame)
  range_n: 44.5
