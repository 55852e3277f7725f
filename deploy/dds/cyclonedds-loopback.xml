<?xml version="1.0" encoding="UTF-8"?>
<!--
  impactsim's default Cyclone DDS configuration: loopback only.
  Server, impactctl, tests and CI use it whenever CYCLONEDDS_URI is unset
  (it is compiled into the binaries from this file). Nothing is sent on any
  interface but lo: no multicast, unicast discovery to 127.0.0.1 only.
-->
<CycloneDDS xmlns="https://cdds.io/config">
  <Domain Id="any">
    <General>
      <Interfaces>
        <NetworkInterface name="lo"/>
      </Interfaces>
      <AllowMulticast>false</AllowMulticast>
      <DontRoute>true</DontRoute>
    </General>
    <Discovery>
      <ParticipantIndex>auto</ParticipantIndex>
      <!-- One participant per process: covers a server, subscribers and the
           tests' processes running at the same time on one machine. -->
      <MaxAutoParticipantIndex>60</MaxAutoParticipantIndex>
      <Peers>
        <Peer Address="127.0.0.1"/>
      </Peers>
    </Discovery>
    <Internal>
      <!-- Ask the readers for an ACK with every write. Cyclone 0.10 gives
           KEEP_LAST writers (all of ours) no unacknowledged-data limit and
           so asks for an ACK only once a writer has been idle for 0.8 x
           this interval (default 100 ms): a state writer that never pauses
           that long (many jobs streaming) is never acknowledged, and keeps
           every sample it wrote, finished jobs' included, until it does. -->
      <HeartbeatInterval>1 us</HeartbeatInterval>
    </Internal>
  </Domain>
</CycloneDDS>
