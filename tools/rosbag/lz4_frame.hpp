// One LZ4 frame (the LZ4 Frame Format 1.6.x, as liblz4's LZ4F API reads it)
// decompressed into a buffer of its known size: MCAP chunks and ROS 1 bag
// chunks (roslz4 writes standard frames) both state their uncompressed size.
#pragma once

#include <cstddef>
#include <string>
#include <string_view>

#include "storage/status.hpp"

namespace fleetmap::rosbag {

// kDataLoss "`fail`<reason>" when the frame is damaged, ends early or does
// not fill exactly `out_size` bytes.
Status lz4_frame_decompress(std::string_view in, char* out, std::size_t out_size, const std::string& fail);

}  // namespace fleetmap::rosbag
