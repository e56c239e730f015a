<?xml version="1.0" encoding="UTF-8"?>
<!--
  Fast DDS profiles of the Super-B graph (scripts/env.sh points FASTRTPS_DEFAULT_PROFILES_FILE
  here; docs/lab-network.md, "Service responses").

  "service" is the profile rmw_fastrtps gives every service's response writer. Before it sends a
  response, the server waits for the client's response reader to be matched for at most the
  writer's reliability max_blocking_time, 100 ms by default, and then drops the response
  ("failed to send response (timeout): client will not receive response"): the call never
  completes although the server acted on it (a recording started, an axis locked). Discovery of
  that reader can take longer than 100 ms on a loaded machine. 2 s is long enough for discovery
  and short enough not to hang a server on a client that is not there.
  Only the wait time is set: the QoS kinds still come from the ROS QoS profile of the service.
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <data_writer profile_name="service">
      <qos>
        <reliability>
          <max_blocking_time>
            <sec>2</sec>
            <nanosec>0</nanosec>
          </max_blocking_time>
        </reliability>
      </qos>
    </data_writer>
  </profiles>
</dds>
