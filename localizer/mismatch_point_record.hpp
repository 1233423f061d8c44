// The unsupported-point records TileMismatchMonitor keeps per window: shared
// by the per-scan observe path, which writes them, and the per-window
// judgement, which reads them.
#pragma once

#include <cstdint>

namespace fleetmap {

// Unsupported-point records carry the scan number and, in the top bit,
// whether the point was unexplained.
constexpr std::uint32_t kUnexplainedBit = 0x80000000u;
constexpr std::uint32_t kScanMask = 0x7fffffffu;

}  // namespace fleetmap
