<?xml version="1.0" encoding="UTF-8"?>
<!--
  Cyclone DDS 0.10 configuration example with iceoryx shared memory, for subscribers on the same
  host as pceslamd (which enables it itself with dds.shared_memory: true):
      iox-roudi -c /etc/pceslam/roudi.toml &
      CYCLONEDDS_URI=file:///etc/pceslam/cyclonedds-shm.xml my_subscriber
  RouDi must run before any process that enables shared memory: without it, iceoryx waits about
  60 s and then terminates the process (pceslamd checks and falls back to the network). Stopping
  RouDi sends SIGTERM to every process still registered with it, so stop the subscribers first.

  Shared memory is used per reader/writer pair on one host when (Cyclone 0.10 dds_writer.c,
  dds_reader.c; SENSORS.md section 8): the type is fixed-size (pceslam/pose is) or serialisable
  into a chunk, history is KEEP_LAST with depth <= 16 for TRANSIENT_LOCAL, durability is VOLATILE
  or TRANSIENT_LOCAL, liveliness AUTOMATIC, deadline infinite, ignorelocal NONE. Anything else,
  and any reader on another host, goes over the network as usual.
-->
<CycloneDDS xmlns="https://cdds.io/config">
  <Domain id="any">
    <!-- Interfaces: as in cyclonedds.xml (not pinned here, so that the file also serves as
         pceslamd's dds.config_file next to dds.interface). -->
    <SharedMemory>
      <Enable>true</Enable>
      <!-- off, fatal, error, warn, info (the default: chatty), debug, verbose -->
      <!-- error: iceoryx warns every 0.3 s once its RouDi is gone; pceslamd says that once itself -->
      <LogLevel>error</LogLevel>
      <!-- Cyclone decides that a reader and a writer share memory when their iceoryx locators
           match; by default the locator is derived from one of the host's MAC addresses.
           Processes pinned to different interfaces then get different locators and receive
           both through shared memory and the network (every sample twice); SharedMemory/Locator
           overrides it (options.md) - give all processes on the host the same one. -->
    </SharedMemory>
  </Domain>
</CycloneDDS>
