<?xml version="1.0" encoding="UTF-8"?>
<!-- Cyclone DDS on loopback only, without multicast (lo has none here): discovery by
     unicast to the peer 127.0.0.1 (its well-known SPDP ports for participant indices
     0..MaxAutoParticipantIndex). For tests/integration/ros2_dds/subscribe.py. -->
<CycloneDDS xmlns="https://cdds.io/config">
  <Domain Id="any">
    <General>
      <Interfaces>
        <NetworkInterface name="lo"/>
      </Interfaces>
      <AllowMulticast>false</AllowMulticast>
    </General>
    <Discovery>
      <Peers>
        <Peer address="127.0.0.1"/>
      </Peers>
      <ParticipantIndex>auto</ParticipantIndex>
    </Discovery>
  </Domain>
</CycloneDDS>
