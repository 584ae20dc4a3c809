// ldm-node's parameter file: TOML in, atomic TOML out.
#include "ldm/node/param_file.hpp"

#include <fcntl.h>
#include <sys/stat.h>
#include <toml++/toml.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <filesystem>
#include <sstream>
#include <vector>

namespace ldm::node {
namespace {

// A parameter file is a few hundred bytes; past this it is not one.
constexpr std::size_t kMaxFileBytes = 64 * 1024;

std::string line_of(const toml::source_region& where) { return "line " + std::to_string(where.begin.line); }

struct Fd {
  int fd = -1;
  ~Fd() {
    if (fd >= 0) ::close(fd);
  }
};

// The whole file into `text`. False with `error` set when it cannot be read; `missing` when it
// does not exist (not an error for load()).
bool read_text(const std::string& path, std::string& text, bool& missing, std::string& error) {
  missing = false;
  Fd f{::open(path.c_str(), O_RDONLY | O_CLOEXEC | O_NOCTTY)};
  if (f.fd < 0) {
    if (errno == ENOENT) {
      missing = true;
      return true;
    }
    error = std::string("cannot open: ") + std::strerror(errno);
    return false;
  }
  struct stat info {};
  if (::fstat(f.fd, &info) != 0) {
    error = std::string("cannot read: ") + std::strerror(errno);
    return false;
  }
  if (!S_ISREG(info.st_mode)) {
    error = S_ISDIR(info.st_mode) ? "is a directory, not a parameter file" : "is not a regular file";
    return false;
  }
  text.clear();
  char buffer[4096];
  for (;;) {
    const ssize_t n = ::read(f.fd, buffer, sizeof buffer);
    if (n < 0) {
      if (errno == EINTR) continue;
      error = std::string("cannot read: ") + std::strerror(errno);
      return false;
    }
    if (n == 0) break;
    text.append(buffer, static_cast<std::size_t>(n));
    if (text.size() > kMaxFileBytes) {
      error = "larger than 64 KiB, not a parameter file";
      return false;
    }
  }
  if (text.find('\0') != std::string::npos) {
    error = "contains NUL bytes, not a TOML text file";
    return false;
  }
  return true;
}

bool write_all(int fd, const std::string& text) {
  std::size_t done = 0;
  while (done < text.size()) {
    const ssize_t n = ::write(fd, text.data() + done, text.size() - done);
    if (n < 0) {
      if (errno == EINTR) continue;
      return false;
    }
    done += static_cast<std::size_t>(n);
  }
  return true;
}

}  // namespace

ParamFile::ParamFile(std::string path, std::FILE* report, std::string program)
    : path_{std::move(path)}, report_{report}, program_{std::move(program)} {}

std::optional<std::string> ParamFile::load(can::NodeParams& params, ParamsGiven& given, bool& found,
                                           std::optional<Curve>* curve, bool* cleared) const {
  found = false;
  if (cleared != nullptr) *cleared = false;
  if (path_.empty()) return std::nullopt;
  std::string text, error;
  bool missing = false;
  if (!read_text(path_, text, missing, error)) return path_ + ": " + error;
  if (missing) return std::nullopt;
  found = true;
  toml::table doc;
  try {
    doc = toml::parse(text, path_);
  } catch (const toml::parse_error& e) {
    std::string what{e.description()};
    if (e.source().begin.line > 0) what = line_of(e.source()) + ": " + what;
    return path_ + ": " + what;
  }
  can::NodeParams read = params;
  ParamsGiven marks = given;
  // The saved curve: two arrays of integers, as many each, a table make_curve takes.
  const toml::node* duties = doc.get("curve_duty_q16");
  const toml::node* rests = doc.get("curve_rest_nm");
  std::optional<Curve> table;
  bool clear = false;
  if (duties != nullptr || rests != nullptr) {
    const toml::node* one = duties != nullptr ? duties : rests;
    const std::string where = path_ + ": " + line_of(one->source()) + ": ";
    if (duties == nullptr || rests == nullptr)
      return where + "curve_duty_q16 and curve_rest_nm come together (the saved static curve)";
    const toml::array* du = duties->as_array();
    const toml::array* re = rests->as_array();
    if (du == nullptr || re == nullptr || du->size() != re->size())
      return where + "curve_duty_q16 and curve_rest_nm must be arrays of integers of one length";
    clear = du->empty();  // a saved clear
    std::vector<CurvePoint> points;
    for (std::size_t i = 0; i < du->size(); ++i) {
      const bool integers = (*du)[i].is_integer() && (*re)[i].is_integer();
      const std::int64_t d = integers ? (*du)[i].value<std::int64_t>().value_or(0) : 0;
      const std::int64_t x = integers ? (*re)[i].value<std::int64_t>().value_or(0) : 0;
      if (!integers || d < -Duty::kOne || d > Duty::kOne || x <= -(std::int64_t{1} << 30) ||
          x >= (std::int64_t{1} << 30))
        return where + "curve point " + std::to_string(i + 1) +
               ": an integer duty_q16 within +-65536 and rest_nm within +-2^30 each";
      points.push_back(
          CurvePoint{Duty::from_q16(static_cast<std::int32_t>(d)), PositionNm{static_cast<std::int32_t>(x)}});
    }
    if (!clear) {
      std::size_t bad = 0;
      const auto made = make_curve(points, bad);
      if (!made.ok())
        return where + "the saved curve: " + to_string(made.error()) + " (point " + std::to_string(bad + 1) +
               ")";
      table = made.value();
    }
  }
  for (const auto& [name, node] : doc) {
    if (name.str() == "curve_duty_q16" || name.str() == "curve_rest_nm") continue;
    const can::ParamInfo* info = nullptr;
    for (const can::ParamInfo& p : can::kParams) {
      if (name.str() == p.name) info = &p;
    }
    const std::string where = path_ + ": " + line_of(node.source()) + ": ";
    if (info == nullptr) {
      std::string known;
      for (const can::ParamInfo& p : can::kParams) known += std::string(known.empty() ? "" : ", ") + p.name;
      return where + "unknown key '" + std::string(name.str()) + "' (known: " + known + ")";
    }
    const std::string unit = *info->unit != '\0' ? std::string(" ") + info->unit : std::string();
    if (!node.is_integer())
      return where + info->name + " must be an integer" + (unit.empty() ? "" : " (in" + unit + ")");
    const std::int64_t v = node.value<std::int64_t>().value_or(0);
    if (v < info->min || v > info->max)
      return where + info->name + " = " + std::to_string(v) + " is outside " + std::to_string(info->min) +
             ".." + std::to_string(info->max) + unit;
    *read.field(info->id) = static_cast<std::int32_t>(v);
    marks.set(info->id);
  }
  params = read;
  given = marks;
  if (curve != nullptr) *curve = table;
  if (cleared != nullptr) *cleared = clear;
  return std::nullopt;
}

std::string format_params(const can::NodeParams& params, const Curve* curve, bool cleared) {
  std::ostringstream os;
  os << "# The node's parameters (the CAN protocol's, in its units), written by SaveParams.\n"
        "# Calibration, limit, tick and node id take effect at the next start (ldm-node: --node overrides\n"
        "# node_id; ldmd: these override its configuration).\n";
  for (const can::ParamInfo& p : can::kParams) {
    os << p.name << " = " << params.get(p.id);
    if (*p.unit != '\0') os << "  # " << p.unit;
    os << "\n";
  }
  if (curve != nullptr) {
    os << "# The static curve installed (duty in Q16, 65536 = 100 %; its rest in nm): at the next start it\n"
          "# takes precedence over --curve / [model] curve.\n";
    std::ostringstream duties, rests;
    for (std::size_t i = 0; i < curve->size(); ++i) {
      duties << (i == 0 ? "" : ", ") << curve->point(i).duty.q16();
      rests << (i == 0 ? "" : ", ") << curve->point(i).rest.nm();
    }
    os << "curve_duty_q16 = [" << duties.str() << "]\ncurve_rest_nm = [" << rests.str() << "]\n";
  } else if (cleared) {
    os << "# The static curve was cleared: at the next start no table (the linear gain), over --curve /\n"
          "# [model] curve.\ncurve_duty_q16 = []\ncurve_rest_nm = []\n";
  }
  return os.str();
}

std::uint16_t ParamFile::fail(Code code, const std::string& why) {
  last_error_ = why;
  if (report_ != nullptr) {
    std::fprintf(report_, "%s: SaveParams: %s (code %u)\n", program_.c_str(), why.c_str(),
                 static_cast<unsigned>(code));
    std::fflush(report_);
  }
  return code;
}

std::uint16_t ParamFile::save(const can::NodeParams& params, const Curve* curve) {
  if (path_.empty()) return fail(kNoFile, "no parameter file (start ldm-node with --params FILE)");
  if (!params.valid()) return fail(kInvalid, "a parameter is outside its range; nothing written");
  const std::string text = format_params(params, curve, curve == nullptr && configured_curve_);
  const std::string tmp = temp_path();
  {
    Fd f{::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC | O_NOCTTY, 0644)};
    if (f.fd < 0) return fail(kCreate, tmp + ": cannot create: " + std::strerror(errno));
    if (!write_all(f.fd, text)) {
      const int e = errno;
      ::unlink(tmp.c_str());
      return fail(kWrite, tmp + ": cannot write: " + std::strerror(e));
    }
    if (::fsync(f.fd) != 0) {
      const int e = errno;
      ::unlink(tmp.c_str());
      return fail(kSync, tmp + ": fsync: " + std::strerror(e));
    }
    const int fd = f.fd;
    f.fd = -1;
    if (::close(fd) != 0) {
      const int e = errno;
      ::unlink(tmp.c_str());
      return fail(kWrite, tmp + ": close: " + std::strerror(e));
    }
  }
  if (::rename(tmp.c_str(), path_.c_str()) != 0) {
    const int e = errno;
    ::unlink(tmp.c_str());
    return fail(kRename, "cannot rename " + tmp + " to " + path_ + ": " + std::strerror(e));
  }
  // The rename is durable once the directory is on disk.
  const std::filesystem::path parent = std::filesystem::path(path_).parent_path();
  const std::string dir = parent.empty() ? std::string(".") : parent.string();
  Fd d{::open(dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC)};
  if (d.fd < 0)
    return fail(kSyncDir, dir + ": cannot open the directory to fsync it: " + std::strerror(errno));
  if (::fsync(d.fd) != 0) return fail(kSyncDir, dir + ": fsync: " + std::strerror(errno));
  last_error_.clear();
  ++saves_;
  return kOk;
}

std::string model_error_text(const can::NodeParams& p, ModelError e) {
  return "the calibration (omega_urad_s " + std::to_string(p.omega_urad_s) + ", zeta_ppm " +
         std::to_string(p.zeta_ppm) + ", gain_nm_per_duty " + std::to_string(p.gain_nm_per_duty) +
         ", tick_us " + std::to_string(p.tick_us) + ") is no model the firmware can run: " + to_string(e);
}

}  // namespace ldm::node
