<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>diesel_ros</name>
  <version>0.1.0</version>
  <description>
    Neural modelling and control of a turbocharged Diesel engine with pollution constraints
    (Ouladsine, Bloch, Dovifaaz): a virtual engine, MCAP recording, NNOE identification with
    Levenberg-Marquardt and FPE, and an online-trained neural speed/opacity controller.
  </description>
  <maintainer email="diesel-ros@example.invalid">diesel_ros developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
