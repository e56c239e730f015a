<?xml version="1.0" encoding="UTF-8" ?>
<!-- Fast DDS profile for the rig and lab PCs (docs/lab-network.md, "Why a short outage costs
     more than its length"): every DataWriter sends a heartbeat every 100 ms instead of every
     3 s, so that a reader repairs what a short outage lost within ~0.1 s of the link returning,
     also for a writer whose history is not full yet (Fast DDS piggybacks a heartbeat on every
     message only once the history is full). Use: FASTRTPS_DEFAULT_PROFILES_FILE=<this file>. -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <data_writer profile_name="superb_lab_writer" is_default_profile="true">
    <times>
      <heartbeatPeriod>
        <sec>0</sec>
        <nanosec>100000000</nanosec>
      </heartbeatPeriod>
    </times>
  </data_writer>
</profiles>
