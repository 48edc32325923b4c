<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>voa_trials</name>
  <version>0.1.0</version>
  <description>Closed-loop trials (voa trial): simulated episodes per assistance policy (no help, VOA, random, oracle, sequential, the helper's own model) through the actor's, the helper's and the simulator's code paths without DDS; grasp success with Wilson intervals.</description>
  <maintainer email="voa-grasp@example.org">VOA-Grasp team</maintainer>
  <license>BSD-3-Clause</license>
  <exec_depend>voa_actor</exec_depend>
  <exec_depend>voa_core</exec_depend>
  <exec_depend>voa_helper</exec_depend>
  <exec_depend>voa_sim_bridge</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-scipy</test_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
