<?xml version="1.0" encoding="UTF-8" ?>
<!-- The stack's DDS transports by default (padai stack up; src/padai_ros/network.py): UDP on
     the loopback interface only, and shared memory. No socket of a node is bound to another
     interface, so nothing of a run is reachable from the network. padai stack up - -network
     leaves the transports to Fast DDS's defaults (for nodes on several hosts). -->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>loopback_udp</transport_id>
        <type>UDPv4</type>
        <interfaceWhiteList>
          <address>127.0.0.1</address>
        </interfaceWhiteList>
      </transport_descriptor>
      <transport_descriptor>
        <transport_id>shared_memory</transport_id>
        <type>SHM</type>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="padai_loopback" is_default_profile="true">
      <rtps>
        <userTransports>
          <transport_id>loopback_udp</transport_id>
          <transport_id>shared_memory</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
        <!-- Participants announce themselves every 100 ms for their first 3 s (Fast DDS: 5
             times, then every 3 s): a node that starts after another's first burst used to be
             discovered up to 3 s late, which was most of the stack's start-up. -->
        <builtin>
          <discovery_config>
            <initialAnnouncements>
              <count>30</count>
              <period>
                <sec>0</sec>
                <nanosec>100000000</nanosec>
              </period>
            </initialAnnouncements>
          </discovery_config>
        </builtin>
      </rtps>
    </participant>
  </profiles>
</dds>
