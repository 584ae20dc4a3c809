// Runs the built ldm-sim binary for the CLI tests: exit status, stdout and stderr of one call,
// and a scratch directory per test.
#pragma once

#include <filesystem>
#include <string>
#include <vector>

namespace ldm::sim::test {

struct CliResult {
  int status = -1;  // exit status; 128 + signal if it died
  std::string out;
  std::string err;
};

// How to run it: stdout to a given file instead of captured (e.g. /dev/full; `out` then stays
// empty), and a limit on the child's address space in bytes (0: none).
struct RunOptions {
  std::string stdout_path;
  unsigned long long address_limit = 0;
};

// Runs ldm-sim with `args` (no shell: each is one argv entry).
CliResult run_sim(const std::vector<std::string>& args, const RunOptions& options = {});

// A fresh empty directory under the system temp dir, removed by the destructor.
class TempDir {
 public:
  TempDir();
  ~TempDir();
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;
  const std::filesystem::path& path() const { return path_; }
  std::filesystem::path operator/(const std::string& name) const { return path_ / name; }

 private:
  std::filesystem::path path_;
};

std::string read_text(const std::filesystem::path& path);
void write_text(const std::filesystem::path& path, const std::string& text);

// Number of lines in `text` (a final line without '\n' counts).
int line_count(const std::string& text);

}  // namespace ldm::sim::test
