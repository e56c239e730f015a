# Ds4 parameter set: thesis chapter 3, Table I (SI units). Every CoM at mid-length, q = 0.
# The tabulated counter-masses are rounded; balance.solve_counter_masses re-solves them.
name: ds4
description: Design solution 4 (CIM + two Case II inverted four-bars), chapter 3 Table I
cim:
  counter_angle_offsets_deg: [270.0, 90.0]
  beams:
    beam_1:  {length_m: 0.200, com_p_m: 0.100, com_q_m: 0.0, mass_kg: 0.3900, inertia_kgm2: 0.001300000}
    beam_2:  {length_m: 0.100, com_p_m: 0.050, com_q_m: 0.0, mass_kg: 0.1950, inertia_kgm2: 0.000162500}
    beam_3:  {length_m: 0.100, com_p_m: 0.050, com_q_m: 0.0, mass_kg: 0.1950, inertia_kgm2: 0.000162500}
    beam_4:  {length_m: 0.200, com_p_m: 0.100, com_q_m: 0.0, mass_kg: 0.3900, inertia_kgm2: 0.001300000}
    beam_1s: {length_m: 0.050, com_p_m: 0.025, com_q_m: 0.0, mass_kg: 0.0975, inertia_kgm2: 0.000020312}
    beam_2s: {length_m: 0.080, com_p_m: 0.040, com_q_m: 0.0, mass_kg: 0.1560, inertia_kgm2: 0.000083200}
    beam_3s: {length_m: 0.080, com_p_m: 0.040, com_q_m: 0.0, mass_kg: 2.8275, inertia_kgm2: 0.000083200}
    beam_4s: {length_m: 0.050, com_p_m: 0.025, com_q_m: 0.0, mass_kg: 0.0975, inertia_kgm2: 0.000020312}
payload: {mass_kg: 0.0, inertia_kgm2: 0.0, com_p_m: 0.100}
four_bars:
  dof1:
    l1_m: 0.070
    l2_m: 0.230
    l3_m: 0.070
    l4_m: 0.230
    ground_angle_deg: null
    ground_angle_centre_deg: 45.0
    link1:   {com_m: 0.035, mass_kg: 0.1365, inertia_kgm2: 0.000055737}
    coupler: {com_m: 0.115, mass_kg: 0.8970, inertia_kgm2: 0.003954275}
    link3:   {com_m: 0.035, mass_kg: 0.1365, inertia_kgm2: 0.000055737}
  dof2:
    l1_m: 0.070
    l2_m: 0.230
    l3_m: 0.070
    l4_m: 0.230
    ground_angle_deg: null
    ground_angle_centre_deg: 45.0
    link1:   {com_m: 0.035, mass_kg: 0.1365, inertia_kgm2: 0.000055737}
    coupler: {com_m: 0.115, mass_kg: 0.8970, inertia_kgm2: 0.003954275}
    link3:   {com_m: 0.035, mass_kg: 0.1365, inertia_kgm2: 0.000055737}
counter_masses:
  corrected:
    dof1:
      coupler: {position_m: 0.150, mass_kg: 6.2066, inertia_kgm2: 0.043958399}
      link3:   {position_m: 0.010, mass_kg: 30.9965, inertia_kgm2: 0.013075564}
    dof2:
      coupler: {position_m: 0.150, mass_kg: 4.2624, inertia_kgm2: 0.038608256}
      link3:   {position_m: 0.005, mass_kg: 44.2411, inertia_kgm2: 0.003301417}
actuators:
  rotor_inertia_kgm2: 0.0
  torque_limit_nm: 131.0
  velocity_limit_rad_s: 30.0
friction:
  viscous_nms_per_rad: 0.0
  coulomb_nm: 0.0
  smoothing_rad_s: 0.01
limits:
  theta1_deg: [20.0, 70.0]
  theta2_deg: [110.0, 160.0]
  min_singularity_margin: 0.2
load_cells:
  x_cell_offset_m: 0.13
  reference_point_m: null
  range_n: 44.5
