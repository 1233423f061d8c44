#include "tools/rosbag/ros1_bag.hpp"

#include <filesystem>
#include <map>

#include "tools/rosbag/ros1_bag_records.hpp"

#ifdef FLEETMAP_HAVE_ROS1
#include <rosbag/bag.h>
#include <rosbag/view.h>
#endif

namespace fleetmap::rosbag {

#ifdef FLEETMAP_HAVE_ROS1

bool ros1_bags_supported() { return true; }

namespace {

// The largest message copied out of a bag (the MCAP reader's record limit).
constexpr std::uint32_t kMaxMessageBytes = 512u << 20;

Status read_messages(const std::string& path, const BagCallbacks& callbacks) {
  ::rosbag::Bag bag(path, ::rosbag::bagmode::Read);
  ::rosbag::View view(bag);
  std::map<std::string, BagTopic> topics;
  for (const ::rosbag::ConnectionInfo* c : view.getConnections()) {
    if (topics.count(c->topic) != 0) continue;
    BagTopic& t = topics[c->topic];
    t = {c->topic, c->datatype, "ros1"};
    if (callbacks.on_topic) FLEETMAP_RETURN_IF_ERROR(callbacks.on_topic(t));
  }
  std::vector<std::uint8_t> buffer;
  BagMessage m;
  m.file = path;
  std::uint64_t index = 0;
  for (const ::rosbag::MessageInstance& mi : view) {
    const std::uint32_t size = mi.size();
    if (size > kMaxMessageBytes) {
      return ResourceExhausted(path + ": message " + std::to_string(index) + " on " + mi.getTopic() + " of " +
                               std::to_string(size) + " bytes exceeds the limit");
    }
    buffer.resize(size);
    ::ros::serialization::OStream stream(buffer.data(), size);
    mi.write(stream);
    m.topic = &topics.at(mi.getTopic());
    m.log_time_ns = mi.getTime().toNSec();
    m.data = std::string_view(reinterpret_cast<const char*>(buffer.data()), size);
    m.offset = index++;
    if (callbacks.on_message) {
      FLEETMAP_RETURN_IF_ERROR(
          callbacks.on_message(m).with_context(path + " message " + std::to_string(m.offset) + " " + mi.getTopic()));
    }
  }
  return Status::Ok();
}

}  // namespace

Status read_ros1_bag(const std::string& path, const BagCallbacks& callbacks) {
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) return NotFound("bag " + path + " does not exist");
  // The records checked before the library sees them (it names no offsets
  // and trusts the lengths it reads); chunks opened only when it fails.
  FLEETMAP_RETURN_IF_ERROR(check_ros1_bag(path).status());
  std::string reason;
  try {
    return read_messages(path, callbacks);
  } catch (const ::rosbag::BagUnindexedException&) {
    reason = "ROS 1 bag is unindexed (a recording cut short; `rosbag reindex` repairs it)";
  } catch (const std::exception& e) {
    reason = std::string("cannot read the ROS 1 bag: ") + e.what();
  }
  Ros1BagCheckOptions deep;
  deep.open_chunks = true;
  FLEETMAP_RETURN_IF_ERROR(check_ros1_bag(path, deep).status());
  return DataLoss(path + ": " + reason + " (its records and chunks are intact)");
}

#else

bool ros1_bags_supported() { return false; }

Status read_ros1_bag(const std::string& path, const BagCallbacks&) {
  return Unimplemented(path + ": ROS 1 bags need librosbag-storage-dev when fleetmap is built");
}

#endif

}  // namespace fleetmap::rosbag
