# Calibration of the three Futek load cells of the Super-B rig (read by loadcell_node, parameter
# `calibration_file`; format in docs/loadcells.md). Cell order is the DAQ channel order and the
# order of superb_msgs/LoadCellBlock: 0 = y cell, 1 = x cell at -lever, 2 = x cell at +lever.
#
# cell force [N] = sensitivity [N/count] * (raw_count - offset_counts)     (before tare)
# Each cell reports the force the mechanism puts on the base along its axis (+x or +y of
# loadcell_link), at `position` [m] in loadcell_link. Fx = sum of x cells, Fy = y cell,
# Mz = sum(x*F for y cells) - sum(y*F for x cells) = 0.13 * (F_x_neg - F_x_pos) here.
# The nominal sensitivity 1e-5 N/count puts +-83.9 N at the 24-bit rails; replace it and the
# offsets by the values of the cells' calibration certificates (and amplifier gains) on a real rig.
loadcells:
  sample_rate: 10000.0          # Hz, DAQ hardware sample clock (nominal)
  cells:
    - name: y
      axis: y
      position: [0.0, 0.0]
      sensitivity: 1.0e-5       # N per count
      offset_counts: 0          # raw reading at zero load
      range: 44.5               # N, rated range (saturation flag at |F| >= range)
    - name: x_neg
      axis: x
      position: [0.0, -0.13]
      sensitivity: 1.0e-5
      offset_counts: 0
      range: 44.5
    - name: x_pos
      axis: x
      position: [0.0, 0.13]
      sensitivity: 1.0e-5
      offset_counts: 0
      range: 44.5
