<?xml version="1.0" encoding="UTF-8" ?>
<!-- The Fast DDS peer's participant (tests/interop/fastdds/peer.cpp): UDPv4 on 127.0.0.1 only,
     no shared memory (no builtin transports), no multicast, discovery by unicast to the
     well-known metatraffic ports of domain 0's participants 0-4 on 127.0.0.1
     (7400 + 250 * domain + 10 + 2 * participant: 7410 ... 7418), where RustDDS's nodes listen.
     The peer itself is participant 10 (7430 discovery, 7431 user data), clear of them. It is
     still run inside a loopback-only network namespace (tests/tests/interop_fastdds.rs). -->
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
    </transport_descriptors>
    <participant profile_name="fgmpc_loopback">
      <rtps>
        <name>fgmpc_fastdds_peer</name>
        <participantID>10</participantID>
        <useBuiltinTransports>false</useBuiltinTransports>
        <userTransports>
          <transport_id>loopback_udp</transport_id>
        </userTransports>
        <defaultUnicastLocatorList>
          <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
        </defaultUnicastLocatorList>
        <builtin>
          <metatrafficUnicastLocatorList>
            <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
          </metatrafficUnicastLocatorList>
          <initialPeersList>
            <locator><udpv4><address>127.0.0.1</address><port>7410</port></udpv4></locator>
            <locator><udpv4><address>127.0.0.1</address><port>7412</port></udpv4></locator>
            <locator><udpv4><address>127.0.0.1</address><port>7414</port></udpv4></locator>
            <locator><udpv4><address>127.0.0.1</address><port>7416</port></udpv4></locator>
            <locator><udpv4><address>127.0.0.1</address><port>7418</port></udpv4></locator>
          </initialPeersList>
        </builtin>
      </rtps>
    </participant>
  </profiles>
</dds>
