<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<!-- ROS 1 / ROS 2 manifest: lets catkin_make_isolated, catkin build and colcon build igasa as a plain CMake package
     in a workspace, and rosdep install its Debian dependencies. The version must equal project(VERSION) in
     CMakeLists.txt and every key must map to a package scripts/install_deps.sh installs (CTest package_manifest). -->
<package format="3">
  <name>igasa</name>
  <version>0.1.0</version>
  <description>Learned global point-cloud registration for PCL on a CPU: igasa::Registration, a pcl::Registration
    that registers two clouds from any pose and reports whether the result is valid.</description>
  <maintainer email="maintainers@users.noreply.igasa.example">igasa maintainers</maintainer>
  <license>MIT</license>

  <buildtool_depend>cmake</buildtool_depend>
  <buildtool_depend>pkg-config</buildtool_depend>

  <!-- the library, its headers and its exported CMake package -->
  <depend>eigen</depend>
  <depend>libflann-dev</depend>
  <depend>libpcl-all-dev</depend>
  <depend>nlohmann-json-dev</depend>
  <depend>yaml-cpp</depend>
  <depend>zlib</depend>
  <!-- igasa_register, igasa_synth, igasa_benchmark (IGASA_BUILD_APPS) -->
  <build_depend>cli11</build_depend>
  <!-- furniture archives for igasa_synth (optional in CMake: primitive scenes without it) -->
  <build_depend>libzip-dev</build_depend>

  <test_depend>gtest</test_depend>

  <export>
    <build_type>cmake</build_type>
  </export>
</package>
