<?xml version="1.0" encoding="UTF-8"?>
<!--
  EXAMPLE ONLY, never a default: Cyclone DDS on a LAN, for subscribers on
  other hosts. Use it explicitly:
    CYCLONEDDS_URI=file:///path/to/cyclonedds-lan.example.xml impactsim-server ...
  Replace the interface name and, without multicast, list the peers.
-->
<CycloneDDS xmlns="https://cdds.io/config">
  <Domain Id="any">
    <General>
      <Interfaces>
        <!-- The interface facing the subscribers, e.g. eth0. -->
        <NetworkInterface name="eth0"/>
      </Interfaces>
      <!-- Multicast discovery where the network allows it. -->
      <AllowMulticast>spdp</AllowMulticast>
    </General>
    <Discovery>
      <ParticipantIndex>auto</ParticipantIndex>
      <!-- Without multicast, name the hosts:
      <Peers>
        <Peer Address="192.0.2.10"/>
      </Peers>
      -->
    </Discovery>
    <Internal>
      <!-- As in cyclonedds-loopback.xml: an ACK request with every write,
           or a reliable subscriber never acknowledges a busy server's
           joint states and the server keeps them all. -->
      <HeartbeatInterval>1 us</HeartbeatInterval>
    </Internal>
  </Domain>
</CycloneDDS>
