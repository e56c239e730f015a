# Progress of the sequencer, published while a run executes.

std_msgs/Header header
string campaign
string run_id
string state                     # IDLE, PREFLIGHT, MOVING_TO_START, LOCKING, TARING, RECORDING, RUNNING, SETTLING, STOPPING, UNLOCKING, DONE, ABORTED
uint32 repetition                # current repetition, 1-based
uint32 repetitions
float32 progress                 # 0..1 over the whole run
string message
