// The main of a fuzz target in the normal (g++) build: feeds every file of
// the directories (or the files) named on the command line to
// LLVMFuzzerTestOneInput once, in name order, so the seed corpus and every
// crash turned into a seed are replayed by ctest. Built with
// -fsanitize=fuzzer (FLEETMAP_FUZZ=ON) libFuzzer supplies main instead.
#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size);

int main(int argc, char** argv) {
  namespace fs = std::filesystem;
  std::vector<fs::path> inputs;
  for (int i = 1; i < argc; ++i) {
    const fs::path arg(argv[i]);
    if (fs::is_directory(arg)) {
      for (const auto& entry : fs::directory_iterator(arg)) {
        if (entry.is_regular_file() && entry.path().filename().string()[0] != '.') inputs.push_back(entry.path());
      }
    } else if (fs::is_regular_file(arg)) {
      inputs.push_back(arg);
    } else {
      std::fprintf(stderr, "%s: no such file or directory\n", argv[i]);
      return 2;
    }
  }
  std::sort(inputs.begin(), inputs.end());
  std::size_t replayed = 0;
  for (const fs::path& path : inputs) {
    if (path.filename() == "SOURCE" || path.extension() == ".md") continue;  // provenance, not an input
    // A tellg-sized read: istreambuf_iterator trips GCC 12's -Wnull-dereference.
    std::ifstream in(path, std::ios::binary | std::ios::ate);
    std::vector<char> bytes(static_cast<std::size_t>(std::max<std::streamoff>(0, in.tellg())));
    in.seekg(0);
    in.read(bytes.data(), static_cast<std::streamsize>(bytes.size()));
    LLVMFuzzerTestOneInput(reinterpret_cast<const std::uint8_t*>(bytes.data()), bytes.size());
    ++replayed;
  }
  LLVMFuzzerTestOneInput(nullptr, 0);  // an empty input must be safe too (data() of an empty buffer may be null)
  std::printf("replayed %zu inputs\n", replayed);
  return replayed > 0 ? 0 : 1;
}
