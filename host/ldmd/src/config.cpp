// ldmd's configuration: TOML in, checked DaemonConfig out (config.hpp).
#include "config.hpp"

#include <toml++/toml.h>

#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <initializer_list>
#include <sstream>
#include <vector>

#include "ldm/can_protocol.hpp"
#include "ldm/sim/runner.hpp"

namespace ldm::ldmd {
namespace {

struct Bad {
  std::string message;
};

// The keys of one table, read with their checks; unknown keys are an error at the end.
class Table {
 public:
  Table(const toml::table& t, std::string file, std::string name)
      : t_{t}, file_{std::move(file)}, name_{std::move(name)} {}

  std::string where(const toml::node& n, const std::string& key) const {
    return file_ + ": line " + std::to_string(n.source().begin.line) + ": " + qualified(key);
  }
  std::string qualified(const std::string& key) const { return name_.empty() ? key : name_ + "." + key; }
  [[noreturn]] void fail(const toml::node& n, const std::string& key, const std::string& why) const {
    throw Bad{where(n, key) + ": " + why};
  }
  [[noreturn]] void missing(const std::string& key, const std::string& why) const {
    throw Bad{file_ + ": line " + std::to_string(t_.source().begin.line) + ": " + qualified(key) +
              ": required (" + why + ")"};
  }

  const toml::node* get(const std::string& key) {
    seen_.push_back(key);
    return t_.get(key);
  }
  std::optional<std::string> text(const std::string& key) {
    const toml::node* n = get(key);
    if (n == nullptr) return std::nullopt;
    if (!n->is_string()) fail(*n, key, "must be a string");
    return n->value<std::string>().value_or("");
  }
  std::optional<std::int64_t> integer(const std::string& key, std::int64_t lo, std::int64_t hi,
                                      const char* unit) {
    const toml::node* n = get(key);
    if (n == nullptr) return std::nullopt;
    if (!n->is_integer())
      fail(*n, key, std::string("must be a whole number") + (*unit ? std::string(" (") + unit + ")" : ""));
    const std::int64_t v = n->value<std::int64_t>().value_or(0);
    if (v < lo || v > hi)
      fail(*n, key,
           std::to_string(v) + " is outside " + std::to_string(lo) + ".." + std::to_string(hi) +
               (*unit ? std::string(" ") + unit : ""));
    return v;
  }
  std::optional<double> number(const std::string& key, double lo, double hi, const char* unit) {
    const toml::node* n = get(key);
    if (n == nullptr) return std::nullopt;
    if (!n->is_number()) fail(*n, key, std::string("must be a number (") + unit + ")");
    const double v = n->value<double>().value_or(0.0);
    if (!std::isfinite(v) || v < lo || v > hi) {
      std::ostringstream os;
      os << v << " is outside " << lo << ".." << hi << " " << unit;
      fail(*n, key, os.str());
    }
    return v;
  }
  // A key's text that must be one of `choices`.
  std::optional<std::string> choice(const std::string& key, std::initializer_list<const char*> choices) {
    const toml::node* n = t_.get(key);
    auto v = text(key);
    if (!v) return v;
    std::string list;
    for (const char* c : choices) {
      if (*v == c) return v;
      list += std::string(list.empty() ? "" : ", ") + c;
    }
    fail(*n, key, "'" + *v + "' is not one of " + list);
  }
  const toml::table* table(const std::string& key) {
    const toml::node* n = get(key);
    if (n == nullptr) return nullptr;
    if (!n->is_table()) fail(*n, key, "must be a table ({ ... } or [" + qualified(key) + "])");
    return n->as_table();
  }
  // After every read: any key not asked for is unknown.
  void no_others() const {
    for (const auto& [k, n] : t_) {
      const std::string key{k.str()};
      bool known = false;
      for (const std::string& s : seen_) known = known || s == key;
      if (!known) {
        std::string list;
        for (const std::string& s : seen_) list += (list.empty() ? "" : ", ") + s;
        fail(n, key, "unknown key (known here: " + list + ")");
      }
    }
  }
  const std::string& file() const { return file_; }
  const toml::table& raw() const { return t_; }

 private:
  const toml::table& t_;
  std::string file_, name_;
  std::vector<std::string> seen_;
};

LineConfig read_line(Table& parent, const std::string& key, bool required, const std::string& why) {
  const toml::table* t = parent.table(key);
  if (t == nullptr) {
    if (required) parent.missing(key, why);
    return {};
  }
  Table tt{*t, parent.file(), parent.qualified(key)};
  LineConfig c;
  c.chip = tt.text("chip").value_or("");
  if (c.chip.empty()) tt.missing("chip", "the GPIO chip: its label, name (gpiochip0), path or number");
  // A line: a name (text) or an offset (a whole number).
  const toml::node* n = tt.get("line");
  if (n == nullptr) tt.missing("line", "the line's name or offset");
  if (n->is_integer()) {
    const std::int64_t v = n->value<std::int64_t>().value_or(-1);
    if (v < 0 || v > 65535) tt.fail(*n, "line", "an offset must be in 0..65535");
    c.line = std::to_string(v);
  } else if (n->is_string()) {
    c.line = n->value<std::string>().value_or("");
    if (c.line.empty()) tt.fail(*n, "line", "empty line name");
  } else {
    tt.fail(*n, "line", "must be a line name (text) or an offset (whole number)");
  }
  tt.no_others();
  return c;
}

DutyOutputConfig read_duty(Table& parent, const std::string& key, const std::string& why) {
  const toml::table* t = parent.table(key);
  if (t == nullptr) parent.missing(key, why);
  Table tt{*t, parent.file(), parent.qualified(key)};
  DutyOutputConfig d;
  const std::string kind = tt.choice("kind", {"sysfs", "software"}).value_or("sysfs");
  if (kind == "software") {
    d.kind = DutyOutputConfig::Kind::software;
    d.line.chip = tt.text("chip").value_or("");
    if (d.line.chip.empty()) tt.missing("chip", "a software PWM's GPIO chip");
    const toml::node* n = tt.get("line");
    if (n == nullptr) tt.missing("line", "a software PWM's GPIO line, name or offset");
    if (n->is_integer()) {
      const std::int64_t v = n->value<std::int64_t>().value_or(-1);
      if (v < 0 || v > 65535) tt.fail(*n, "line", "an offset must be in 0..65535");
      d.line.line = std::to_string(v);
    } else if (n->is_string() && !n->value<std::string>().value_or("").empty()) {
      d.line.line = n->value<std::string>().value_or("");
    } else {
      tt.fail(*n, "line", "must be a line name (text) or an offset (whole number)");
    }
  } else {
    d.kind = DutyOutputConfig::Kind::sysfs;
    const toml::node* n = tt.get("chip");
    if (n == nullptr) tt.missing("chip", "the PWM chip: pwmchipN or N");
    if (n->is_integer()) {
      d.pwm_chip = "pwmchip" + std::to_string(n->value<std::int64_t>().value_or(0));
    } else if (n->is_string() && !n->value<std::string>().value_or("").empty()) {
      d.pwm_chip = n->value<std::string>().value_or("");
    } else {
      tt.fail(*n, "chip", "must be pwmchipN (text) or N");
    }
    d.channel = static_cast<unsigned>(tt.integer("channel", 0, 255, "").value_or(0));
    d.period_ns =
        static_cast<std::uint32_t>(tt.integer("period_ns", 1000, 100'000'000, "ns").value_or(50'000));
  }
  tt.no_others();
  return d;
}

// [model] curve = [[DUTY_PCT, MM], ...]: the static curve, checked as the firmware checks it.
std::optional<Curve> read_curve(Table& t, const std::string& key) {
  const toml::node* n = t.get(key);
  if (n == nullptr) return std::nullopt;
  const char* shape = "must be an array of [DUTY_PCT, MM] pairs, e.g. [[-30, -16.1], [0, 0], [30, 16.1]]";
  const toml::array* points = n->as_array();
  if (points == nullptr) t.fail(*n, key, shape);
  std::vector<sim::CurvePointSpec> specs;
  for (std::size_t i = 0; i < points->size(); ++i) {
    const toml::node& p = *points->get(i);
    const std::string where = "point " + std::to_string(i + 1) + ": ";
    const toml::array* pair = p.as_array();
    if (pair == nullptr || pair->size() != 2) t.fail(p, key, where + shape);
    const toml::node& duty = *pair->get(0);
    const toml::node& mm = *pair->get(1);
    if (!duty.is_number()) t.fail(p, key, where + "the duty is not a number (percent)");
    if (!mm.is_number()) t.fail(p, key, where + "the rest is not a number (mm)");
    const double duty_pct = duty.value<double>().value_or(0.0);
    const double rest_mm = mm.value<double>().value_or(0.0);
    if (!std::isfinite(duty_pct)) t.fail(p, key, where + "the duty is not a finite number (percent)");
    if (!std::isfinite(rest_mm)) t.fail(p, key, where + "the rest is not a finite number (mm)");
    specs.push_back(sim::CurvePointSpec{duty_pct / 100.0, rest_mm * 1e-3});
  }
  Curve table;
  std::string bad = sim::curve_for(specs, table);
  if (!bad.empty()) {
    // "curve table: point N (...): why": blamed on point N's line; the rest on the key's.
    const std::string prefix = "curve table: ";
    if (bad.rfind(prefix, 0) == 0) bad.erase(0, prefix.size());
    const toml::node* blamed = n;
    std::size_t point = 0;
    if (std::sscanf(bad.c_str(), "point %zu", &point) == 1 && point >= 1 && point <= points->size())
      blamed = points->get(point - 1);
    t.fail(*blamed, key, bad);
  }
  return table;
}

void read_all(const toml::table& doc, const std::string& file, DaemonConfig& c) {
  Table top{doc, file, ""};
  c.consumer = top.text("consumer").value_or("ldmd");
  if (c.consumer.empty() || c.consumer.size() > 31)
    throw Bad{file + ": consumer: 1..31 characters (the name the kernel shows for the lines)"};

  const toml::table* bridge = top.table("bridge");
  if (bridge == nullptr) top.missing("bridge", "the [bridge] table: style and its outputs");
  {
    Table b{*bridge, file, "bridge"};
    const std::string style = b.choice("style", {"pwm_dir", "in1_in2"}).value_or("");
    if (style.empty()) b.missing("style", "pwm_dir (PWM + DIR driver) or in1_in2 (DRV8871-style)");
    BridgeConfig& bc = c.bridge;
    if (style == "pwm_dir") {
      bc.style = BridgeConfig::Style::pwm_dir;
      bc.pwm = read_duty(b, "pwm", "the duty output of a pwm_dir bridge");
      bc.direction = read_line(b, "direction", true, "the DIR line of a pwm_dir bridge");
    } else {
      bc.style = BridgeConfig::Style::in1_in2;
      const std::string decay = b.choice("decay", {"slow", "fast"}).value_or("slow");
      bc.decay = decay == "fast" ? BridgeConfig::Decay::fast : BridgeConfig::Decay::slow;
      bc.in1 = read_duty(b, "in1", "the IN1 output of an in1_in2 bridge");
      bc.in2 = read_duty(b, "in2", "the IN2 output of an in1_in2 bridge");
    }
    bc.enable = read_line(b, "enable", false, "");
    bc.pwm_root = b.text("pwm_root").value_or("/sys/class/pwm");
    if (bc.pwm_root.empty()) throw Bad{file + ": bridge.pwm_root: empty path"};
    b.no_others();
  }

  if (const toml::table* m = top.table("model")) {
    Table t{*m, file, "model"};
    c.model.plant_file = t.text("plant").value_or("");
    c.model.omega_rad_s = t.number("omega_rad_s", 1e-3, 2000.0, "rad/s");
    c.model.zeta = t.number("zeta", 0.0, 10.0, "");
    c.model.gain_mm_per_duty = t.number("gain_mm_per_duty", 1e-6, 2000.0, "mm per full duty");
    c.model.duty_limit_pct = t.number("duty_limit_pct", 0.01, 100.0, "%");
    c.model.curve = read_curve(t, "curve");
    t.no_others();
  }
  if (const toml::table* t = top.table("tick")) {
    Table tt{*t, file, "tick"};
    const can::ParamInfo& tick = *can::find_param(static_cast<std::uint16_t>(can::Param::tick_us));
    c.tick_us = static_cast<std::uint32_t>(tt.integer("us", tick.min, tick.max, "us").value_or(100));
    c.priority = static_cast<int>(tt.integer("priority", 0, 99, "").value_or(40));
    tt.no_others();
  }
  if (const toml::table* t = top.table("can")) {
    Table tt{*t, file, "can"};
    c.can_interface = tt.text("interface").value_or("");
    c.node_id = static_cast<int>(tt.integer("node_id", 1, can::kMaxNode, "").value_or(1));
    tt.no_others();
  }
  if (const toml::table* t = top.table("socket")) {
    Table tt{*t, file, "socket"};
    c.socket_path = tt.text("path").value_or("");
    if (auto mode = tt.text("mode")) {
      std::size_t used = 0;
      unsigned long m = 0;
      try {
        m = std::stoul(*mode, &used, 8);
      } catch (const std::exception&) {
        used = 0;
      }
      if (used != mode->size() || m > 0777)
        throw Bad{file + ": socket.mode: '" + *mode + "' is not an octal permission such as \"0660\""};
      c.socket_mode = static_cast<unsigned>(m);
    }
    tt.no_others();
  }
  if (const toml::table* t = top.table("params")) {
    Table tt{*t, file, "params"};
    c.params_file = tt.text("file").value_or("");
    auto param = [&](const char* key, can::Param p) -> std::optional<int> {
      const can::ParamInfo& info = *can::find_param(static_cast<std::uint16_t>(p));
      auto v = tt.integer(key, info.min, info.max, info.unit);
      return v ? std::optional<int>(static_cast<int>(*v)) : std::nullopt;
    };
    c.watchdog_ms = param("watchdog_ms", can::Param::watchdog_ms);
    c.heartbeat_ms = param("heartbeat_ms", can::Param::heartbeat_ms);
    c.status_ms = param("status_ms", can::Param::status_ms);
    tt.no_others();
  }
  top.no_others();
  if (c.can_interface.empty() && c.socket_path.empty())
    throw Bad{file + ": no way to command the driver: give [can] interface, [socket] path, or both"};
  const bool some = c.model.omega_rad_s || c.model.zeta || c.model.gain_mm_per_duty;
  const bool all = c.model.omega_rad_s && c.model.zeta && c.model.gain_mm_per_duty;
  if (some && !all)
    throw Bad{file + ": [model]: give omega_rad_s, zeta and gain_mm_per_duty together (or plant = FILE)"};
  if (all && !c.model.plant_file.empty())
    throw Bad{file + ": [model]: plant and omega_rad_s/zeta/gain_mm_per_duty: give one of them"};
}

}  // namespace

std::optional<std::string> parse_config(const std::string& text, const std::string& name, DaemonConfig& out) {
  toml::table doc;
  try {
    doc = toml::parse(text, name);
  } catch (const toml::parse_error& e) {
    return name + ": line " + std::to_string(e.source().begin.line) + ": " + std::string(e.description());
  }
  DaemonConfig c;
  c.path = name;
  try {
    read_all(doc, name, c);
  } catch (const Bad& bad) {
    return bad.message;
  }
  out = c;
  return std::nullopt;
}

std::optional<std::string> read_config(const std::string& path, DaemonConfig& out) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return path + ": cannot open the configuration file: " + std::strerror(errno);
  std::ostringstream os;
  os << in.rdbuf();
  if (!in && !in.eof()) return path + ": cannot read: " + std::strerror(errno);
  return parse_config(os.str(), path, out);
}

}  // namespace ldm::ldmd
