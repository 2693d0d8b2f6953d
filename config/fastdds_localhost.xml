<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS participant defaults for the project's processes (scripts/env.sh points
  FASTRTPS_DEFAULT_PROFILES_FILE here unless you set your own).

  One setting: each participant re-announces itself every 0.25 s instead of every 3 s.
  A participant started before the others (a recorder, a live view, a test's probe) is found by a
  newcomer when it answers the newcomer's first announcements; when that exchange is missed, the
  newcomer learns of it only at its next periodic announcement. Measured here, an old participant
  and 5 new ones started at once, 20 starts per setting: the default left 4 of 20 newcomers
  2.4-2.5 s without it (the rest 0.25-0.61 s); with 0.25 s every one found it within 0.60 s.
  Those seconds were lost bag data and missed verdicts (a by-hand recorder's first 2.2 s).
  Cost: one small discovery packet per peer port every 0.25 s per process, on localhost.

  And one for every reliable writer: a heartbeat every 0.1 s instead of every 3 s. A reliable
  reader delivers in order, so a message lost on its way (a reader that fell behind, its
  shared-memory port full) holds back every later message of that writer until the writer's
  next heartbeat lets the reader ask for it again. With 3 s, a recorder that lost one state
  near the end of a run lost the rest of the run: the plant and the controllers left (they
  wait up to 2-5 s for acknowledgements) before the repair, and the held-back messages went
  with them (seen in CI: a bag with 213 of 301 states, two graphs running at once). Fast DDS
  sends the periodic heartbeat only while some reader has not acknowledged everything, so the
  cost is only where there is something to repair.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="delta_localhost" is_default_profile="true">
    <rtps>
      <builtin>
        <discovery_config>
          <leaseAnnouncement>
            <sec>0</sec>
            <nanosec>250000000</nanosec>
          </leaseAnnouncement>
        </discovery_config>
      </builtin>
    </rtps>
  </participant>
  <data_writer profile_name="delta_writer" is_default_profile="true">
    <times>
      <heartbeatPeriod>
        <sec>0</sec>
        <nanosec>100000000</nanosec>
      </heartbeatPeriod>
    </times>
  </data_writer>
</profiles>
