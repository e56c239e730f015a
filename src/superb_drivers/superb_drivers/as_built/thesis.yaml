# As-built overlay "thesis": a simulated Super-B that differs from its model (params/superb.yaml)
# the way the thesis' discussion (section VI) says the real prototype may. Format and merge
# rules: superb_kinematics/as_built.py, docs/identification.md.
#
# Every value below is an ASSUMPTION: the thesis names the deviations and some bounds, never the
# measured values. Sizes were chosen so that the simulated campaign shows what the thesis
# measured: DoF 1's force reduction below DoF 2's (93.6 % vs 97.2 % measured; the model alone
# predicts 99-100 % for both).
name: thesis
description: deviations after thesis section VI (assumed sizes)
base: superb
add:
  counter_masses:
    corrected:
      dof1:
        # "the reaction forces of theta_1 are higher than theta_2 [...] because the
        # counter-masses added to this DoF were too light" -- assumption: about 10 % light.
        coupler: {mass_kg: -0.075}       # 0.70504 -> 0.63004 kg (-10.6 %)
        link3: {mass_kg: -0.140}         # 1.48427 -> 1.34427 kg (-9.4 %)
  four_bars:
    dof1:
      # "Both theta_j are slightly off by 0.2 deg because of manufacturing errors." --
      # assumption: the sign (link 1 welded 0.2 deg further from beam 1 on DoF 1, closer on
      # DoF 2). theta_m_deg is eq. 24's angle, frozen at its nominal 38.333 deg before this.
      theta_m_deg: 0.2
      # "the mass moment of inertia can be off by an estimated maximum of 0.6%" --
      # assumption: the DoF 1 coupler at the bound.
      coupler: {inertia_kgm2: 0.000192}  # +0.6 % of 0.0319838
      # "the links were sanded, altering their mass by a small percentage" -- assumption:
      # DoF 1's link 1 lost 0.5 % (0.56149 -> 0.55868 kg), its CoM unchanged.
      link1: {mass_kg: -0.0028}
    dof2:
      theta_m_deg: -0.2                  # "Both theta_j are slightly off by 0.2 deg" (see above)
      # "can be off by an estimated maximum of 0.6%" -- assumption: DoF 2's link 3 -0.4 %.
      link3: {inertia_kgm2: -0.000074}   # -0.4 % of 0.0185019
  cim:
    beams:
      # "can be off by an estimated maximum of 0.6%" -- assumption: beam 1 +0.6 %.
      beam_1: {inertia_kgm2: 0.0000346}  # +0.6 % of 0.0057666
  actuators:
    # "The supplier's given inertia value of the actuators can also be off, as it is not
    # tested." -- assumption: +3 % (0.00336 -> 0.00346 kg m^2), both actuators.
    rotor_inertia_kgm2: 0.0001
