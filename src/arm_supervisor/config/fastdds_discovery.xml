<?xml version="1.0" encoding="UTF-8"?>
<!--
  Fast DDS participant profile the graph gives its children (FASTRTPS_DEFAULT_PROFILES_FILE, unless
  already set): discovery stays as the network rule sets it (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST);
  only its timing changes. With the defaults (5 initial announcements 100 ms apart, then one every
  3 s) a participant that missed another's first announcements on a loaded machine matched it only
  seconds later, and the recorder lost the first seconds of /joint_states. Measured on this machine:
  in 5 runs without this profile the recorder missed the start of a topic in 3; with it, in none of 4.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="armlab_fast_discovery" is_default_profile="true">
    <rtps>
      <builtin>
        <discovery_config>
          <initialAnnouncements>
            <count>20</count>
            <period><sec>0</sec><nanosec>100000000</nanosec></period>
          </initialAnnouncements>
          <leaseAnnouncement><sec>0</sec><nanosec>500000000</nanosec></leaseAnnouncement>
          <leaseDuration><sec>10</sec><nanosec>0</nanosec></leaseDuration>
        </discovery_config>
      </builtin>
    </rtps>
  </participant>
</profiles>
