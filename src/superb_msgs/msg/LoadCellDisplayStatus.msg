# The load cells' state over one display window of live_view (channel loadcell/display/status,
# published with the window's loadcell/display/min|max|mean; docs/graph.md): what a Foxglove
# indicator shows at the display rate without the full 10 kHz blocks. Not on the ROS graph.

# stamp: ROS time of the window's first sample (as the window's min/max/mean); frame_id: the blocks'.
std_msgs/Header header

uint64 first_sample_index   # DAQ sample counter of the window's first sample
uint32 sample_count         # samples in the window (the window length unless samples were missing)
bool tared                  # every sample of the window had a tare offset applied (LoadCellBlock.tared)
