<?xml version="1.0" encoding="UTF-8" ?>
<!-- Loopback-only Fast DDS profile: UDPv4 on 127.0.0.1, no builtin (multicast/SHM) transports.
     Used by every test, benchmark and the demo so that no DDS packet leaves this machine. -->
<dds xmlns="http://www.eprosima.com">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>apollo_loopback_udpv4</transport_id>
        <type>UDPv4</type>
        <interfaceWhiteList>
          <address>127.0.0.1</address>
        </interfaceWhiteList>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="apollo_loopback" is_default_profile="true">
      <rtps>
        <userTransports>
          <transport_id>apollo_loopback_udpv4</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
      </rtps>
    </participant>
  </profiles>
</dds>
