#include "tools/rosbag/bag_source.hpp"

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>

#include "tools/rosbag/mcap_reader.hpp"
#include "tools/rosbag/ros1_bag.hpp"
#include "tools/rosbag/ros_messages.hpp"

namespace fleetmap::rosbag {

namespace {

namespace fs = std::filesystem;

bool has_extension(const fs::path& p, const char* ext) { return p.extension() == ext; }

// rosbag2's metadata.yaml lists its storage files under
// `relative_file_paths:` as "- name" items; only that list is read.
std::vector<std::string> listed_files(const fs::path& yaml) {
  std::ifstream in(yaml);
  std::vector<std::string> out;
  std::string line;
  bool in_list = false;
  while (std::getline(in, line) && out.size() < 100000) {
    const auto first = line.find_first_not_of(' ');
    if (first == std::string::npos) continue;
    const std::string body = line.substr(first);
    if (body.rfind("relative_file_paths:", 0) == 0) {
      in_list = true;
      continue;
    }
    if (!in_list) continue;
    if (body.rfind("- ", 0) != 0) {
      in_list = false;
      continue;
    }
    std::string name = body.substr(2);
    while (!name.empty() && (name.back() == ' ' || name.back() == '\r')) name.pop_back();
    if (name.size() >= 2 && (name.front() == '"' || name.front() == '\'')) name = name.substr(1, name.size() - 2);
    out.push_back(name);
  }
  return out;
}

}  // namespace

Result<std::vector<std::string>> bag_files(const std::string& path) {
  std::error_code ec;
  if (!fs::exists(path, ec)) return NotFound("bag " + path + " does not exist");
  if (!fs::is_directory(path, ec)) return std::vector<std::string>{path};
  std::vector<std::string> files;
  const fs::path yaml = fs::path(path) / "metadata.yaml";
  if (fs::exists(yaml, ec)) {
    for (const auto& name : listed_files(yaml)) {
      const fs::path p = fs::path(path) / name;
      if (name.find("..") != std::string::npos || fs::path(name).is_absolute()) {
        return InvalidArgument(yaml.string() + ": file name " + name + " leaves the bag directory");
      }
      if (!fs::exists(p, ec)) return NotFound(yaml.string() + " lists " + name + ", which does not exist");
      files.push_back(p.string());
    }
  }
  if (files.empty()) {
    for (const auto& e : fs::directory_iterator(path, ec)) {
      if (has_extension(e.path(), ".mcap") || has_extension(e.path(), ".db3") || has_extension(e.path(), ".bag")) {
        files.push_back(e.path().string());
      }
    }
    std::sort(files.begin(), files.end());
  }
  if (files.empty()) return InvalidArgument("bag directory " + path + " holds no .mcap, .db3 or .bag file");
  return files;
}

Status read_bag(const std::string& path, const BagCallbacks& callbacks) {
  FLEETMAP_ASSIGN_OR_RETURN(const std::vector<std::string> files, bag_files(path));
  // Topics by name, kept for the whole bag so that messages of later split
  // files point at the same BagTopic.
  std::map<std::string, BagTopic> topics;
  auto topic_for = [&](BagTopic t) -> Result<const BagTopic*> {
    auto it = topics.find(t.name);
    if (it != topics.end()) {
      if (it->second.type != t.type) {
        return InvalidArgument("topic " + t.name + " has two types: " + it->second.type + " and " + t.type);
      }
      return &it->second;
    }
    it = topics.emplace(t.name, std::move(t)).first;
    if (callbacks.on_topic) FLEETMAP_RETURN_IF_ERROR(callbacks.on_topic(it->second));
    return &it->second;
  };
  for (const std::string& file : files) {
    if (has_extension(file, ".bag")) {
      FLEETMAP_RETURN_IF_ERROR(read_ros1_bag(file, callbacks));
      continue;
    }
    if (has_extension(file, ".db3")) {
      std::map<const BagTopic*, const BagTopic*> same;
      BagCallbacks inner;
      inner.on_topic = [&](const BagTopic& t) -> Status {
        FLEETMAP_ASSIGN_OR_RETURN(const BagTopic* shared, topic_for(t));
        same[&t] = shared;
        return Status::Ok();
      };
      inner.on_message = [&](const BagMessage& m) -> Status {
        if (!callbacks.on_message) return Status::Ok();
        BagMessage copy = m;
        copy.topic = same.at(m.topic);
        return callbacks.on_message(copy);
      };
      FLEETMAP_RETURN_IF_ERROR(read_rosbag2_sqlite(file, inner));
      continue;
    }
    std::map<std::uint16_t, const BagTopic*> by_channel;
    McapVisitor visitor;
    visitor.on_channel = [&](const McapChannel& c) -> Status {
      BagTopic t{c.topic, normalize_type_name(c.schema_name), c.message_encoding};
      FLEETMAP_ASSIGN_OR_RETURN(by_channel[c.id], topic_for(std::move(t)));
      return Status::Ok();
    };
    BagMessage m;
    m.file = file;
    visitor.on_message = [&](const McapMessage& mm) -> Status {
      if (!callbacks.on_message) return Status::Ok();
      m.topic = by_channel.at(mm.channel->id);
      m.log_time_ns = mm.log_time_ns;
      m.data = mm.data;
      m.offset = mm.file_offset;
      return callbacks.on_message(m);
    };
    FLEETMAP_RETURN_IF_ERROR(read_mcap_file(file, visitor));
  }
  return Status::Ok();
}

}  // namespace fleetmap::rosbag
