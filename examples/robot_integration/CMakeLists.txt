# A robot's own program built against an installed fleetmap SDK:
#   cmake -S examples/robot_integration -B build-example -DCMAKE_PREFIX_PATH=/opt/fleetmap
# (docs/sdk.md). It is a project of its own, not part of fleetmap's build.
cmake_minimum_required(VERSION 3.22)
project(robot_integration LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)

find_package(fleetmap 0.1 REQUIRED)

add_executable(robot_integration main.cpp)
# The localizer, the map store it reads tiles from, and the dataset reader
# that stands in for the robot's sensor drivers.
target_link_libraries(robot_integration PRIVATE fleetmap::localizer fleetmap::storage fleetmap::dataset)
