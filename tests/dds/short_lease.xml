<?xml version="1.0" encoding="UTF-8" ?>
<!-- Tests only (tests/conftest.py): a participant that dies without saying goodbye (SIGKILL) leaves
     the graph after 3 s instead of Fast DDS's 20 s, so fault-injection tests need not wait out the
     default lease. Transports and discovery range stay rmw_fastrtps' (localhost from the environment). -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="sar_tests" is_default_profile="true">
    <rtps>
      <builtin>
        <discovery_config>
          <leaseDuration><sec>3</sec></leaseDuration>
          <leaseAnnouncement><sec>1</sec></leaseAnnouncement>
        </discovery_config>
      </builtin>
    </rtps>
  </participant>
</profiles>
