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

  <!-- ROS 2 -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <!-- Python packages under keys of rosdistro's rosdep/python.yaml (checked with rosdep
       against the kilted distribution). The ones without a key (safetensors, mcap,
       zstandard, lz4, threadpoolctl) are pip installs: README.md, "Install". -->
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>casadi-pip</exec_depend>
  <exec_depend>mcap-ros2-support</exec_depend>
  <exec_depend>python3-rosbags-pip</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-pytest-timeout</test_depend>
  <test_depend>python3-hypothesis</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
