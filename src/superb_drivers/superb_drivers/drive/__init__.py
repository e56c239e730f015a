"""Drive driver core (no ROS): CANopen CiA 402 master for the two Super-B direct drives.

- :mod:`.cia402`: the CiA 402 device profile (objects, state machine, words; shared with the
  simulated drives);
- :mod:`.units`: units on the bus;
- :mod:`.limits`: actuator limits and the trajectory check done before any motion;
- :mod:`.bus`: creating the python-can bus (incl. the loopback socket bridge for simulation);
- :mod:`.master`: the CANopen master (NMT, PDO mapping over SDO, SYNC, heartbeat, EMCY, CSP).
"""
