# Metadata of a recorded run, published latched (transient local) and stored in the bag and beside it.

std_msgs/Header header
string campaign
string run_id
string bag_path
string software_version
string git_commit
string start_reason
string stop_reason               # empty while recording
string metadata_yaml             # plan entry, parameters, calibration, ... as YAML
