// Reads a point stream to its end or its first error, in fixed chunks.
#pragma once

#include <vector>

#include "mapserver/point_stream.hpp"

namespace fleetmap::fuzz {

inline void drain_point_stream(PointStream& stream) {
  std::vector<SourcePoint> chunk(4096);
  for (;;) {
    auto got = stream.read(chunk.data(), chunk.size());
    if (!got.ok() || *got == 0) return;
  }
}

}  // namespace fleetmap::fuzz
