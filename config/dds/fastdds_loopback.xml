<?xml version="1.0" encoding="UTF-8"?>
<!--
  swingboard's Fast DDS profile: all DDS traffic stays on loopback (127.0.0.1).
  No builtin transports (they would multicast discovery on every interface), a single UDPv4
  transport white-listed to 127.0.0.1, unicast metatraffic and unicast initial peers on 127.0.0.1.
  Loaded by scripts/env.sh through FASTDDS_DEFAULT_PROFILES_FILE / FASTRTPS_DEFAULT_PROFILES_FILE.
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>swingboard_loopback_udp</transport_id>
        <type>UDPv4</type>
        <interfaceWhiteList>
          <address>127.0.0.1</address>
        </interfaceWhiteList>
      </transport_descriptor>
    </transport_descriptors>

    <participant profile_name="swingboard_loopback" is_default_profile="true">
      <rtps>
        <userTransports>
          <transport_id>swingboard_loopback_udp</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
        <builtin>
          <metatrafficUnicastLocatorList>
            <locator>
              <udpv4>
                <address>127.0.0.1</address>
              </udpv4>
            </locator>
          </metatrafficUnicastLocatorList>
          <initialPeersList>
            <locator>
              <udpv4>
                <address>127.0.0.1</address>
              </udpv4>
            </locator>
          </initialPeersList>
          <discovery_config>
            <leaseDuration>
              <sec>10</sec>
            </leaseDuration>
          </discovery_config>
        </builtin>
        <participantID>-1</participantID>
      </rtps>
    </participant>
  </profiles>
</dds>
