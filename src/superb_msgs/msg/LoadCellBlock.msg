# A block of consecutive load-cell samples from the hardware-clocked DAQ (about 100 samples at 10 kHz).
# Per-sample arrays have sample_count entries; per-cell arrays are sample-major with 3 entries per
# sample: [s0.cell0, s0.cell1, s0.cell2, s1.cell0, ...]. Cells: 0 = y cell, 1 = x cell at -lever,
# 2 = x cell at +lever (see docs/loadcells.md).

uint8 CELL_Y = 0
uint8 CELL_X_NEG = 1
uint8 CELL_X_POS = 2
uint8 NUM_CELLS = 3

# stamp: ROS time of the first sample, mapped from the DAQ clock with drift estimation (monotonic).
# frame_id: the load-cell reference frame (base frame at the load-cell reference point).
std_msgs/Header header

uint64 first_sample_index   # DAQ hardware sample counter of the first sample (unwrapped, monotonic)
float64 sample_rate         # Hz, DAQ sample rate (sample i is at stamp + i / sample_rate)
uint32 sample_count         # number of samples N in this block
uint64 gap_before           # samples missing between the previous block and this one (0 = contiguous)
bool tared                  # true when a tare offset has been applied to the forces

int32[] raw_counts          # N*3 raw ADC counts (signed 24-bit range)
float32[] cell_forces       # N*3 calibrated cell forces after tare, N
float32[] fx                # N base reaction force along x, N (sum of the two x cells)
float32[] fy                # N base reaction force along y, N (the y cell)
float32[] mz                # N base reaction moment about z at the load-cell reference point, N m
uint8[] saturation          # N bitmask per sample: bit k set = cell k at or beyond its range
