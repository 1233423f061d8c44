#Sensor decoders(sensors /) : Velodyne packets and NMEA 0183.
fleetmap_add_test(sensors_tests SOURCES velodyne_codec_test.cpp nmea_test.cpp velodyne_import_test.cpp
                      real_velodyne_capture_test.cpp LIBS
                      fleetmap::sensors fleetmap::dataset fleetmap::sim)
add_dependencies(sensors_tests fleetmap)
