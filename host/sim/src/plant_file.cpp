// Reads and writes ldm-sim's TOML plant file and holds the table of plant parameters shared with
// the flags.
#include "plant_file.hpp"

#include <fcntl.h>
#include <sys/stat.h>
#include <toml++/toml.h>
#include <unistd.h>

#include <array>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <sstream>

namespace ldm::sim::cli {
namespace {

using P = host::PlantParams;

const std::array<PlantField, 14> kFields{{
    {"mass_kg", "--mass", "KG", "kg", "moving mass in kg", &P::mass_kg, Bound::positive},
    {"damping_ns_per_m", "--damping", "NS_PER_M", "N s/m", "viscous damping in N s/m", &P::damping_ns_per_m,
     Bound::non_negative},
    {"stiffness_n_per_m", "--stiffness", "N_PER_M", "N/m", "spring stiffness in N/m", &P::stiffness_n_per_m,
     Bound::positive},
    {"force_constant_n_per_a", "--force-constant", "N_PER_A", "N/A", "force constant Kf in N/A",
     &P::force_constant_n_per_a, Bound::positive},
    {"resistance_ohm", "--resistance", "OHM", "ohm", "coil resistance in ohm", &P::resistance_ohm,
     Bound::positive},
    {"supply_v", "--supply", "V", "V", "bridge supply voltage in V", &P::supply_v, Bound::positive},
    {"inductance_h", "--inductance", "H", "H", "coil inductance in H (0 for the ideal model)",
     &P::inductance_h, Bound::non_negative},
    {"back_emf_v_s_per_m", "--back-emf", "V_S_PER_M", "V s/m",
     "back-EMF constant in V s/m (0 for the ideal model)", &P::back_emf_v_s_per_m, Bound::non_negative},
    {"friction_n", "--friction", "N", "N", "Coulomb friction in N (0 for the ideal model)", &P::friction_n,
     Bound::non_negative},
    {"cubic_stiffness_n_per_m3", "--cubic-stiffness", "N_PER_M3", "N/m^3",
     "hardening spring k3 in N/m^3, spring force k x + k3 x^3 (0: linear; the full model only)",
     &P::cubic_stiffness_n_per_m3, Bound::non_negative},
    {"force_constant_falloff", "--kf-falloff", "A", "",
     "force constant falling toward the stroke's ends, Kf(x) = Kf (1 - A (x / X)^2), A in [0, 1) (0: "
     "constant; "
     "the full model only)",
     &P::force_constant_falloff, Bound::non_negative},
    {"force_constant_falloff_m", "--kf-falloff-m", "X", "m", "the X of --kf-falloff in m (> 0 with it)",
     &P::force_constant_falloff_m, Bound::non_negative},
    {"stop_low_m", "", "", "m", "lower end stop in m", &P::stop_low_m, Bound::finite},
    {"stop_high_m", "", "", "m", "upper end stop in m", &P::stop_high_m, Bound::finite},
}};

std::string format_value(double value) {
  char text[32];
  std::snprintf(text, sizeof text, "%g", value);
  return text;
}

// A plant file is a few hundred bytes; anything past this is not one.
constexpr std::size_t kMaxFileBytes = 1 << 20;

}  // namespace

std::optional<std::string> read_text_file(const std::string& path, const TextFileKind& kind,
                                          std::string& text) {
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC | O_NOCTTY);
  if (fd < 0) return std::string("cannot open: ") + std::strerror(errno);
  struct Closer {
    int fd;
    ~Closer() { ::close(fd); }
  } closer{fd};
  struct stat info {};
  if (::fstat(fd, &info) != 0) return std::string("cannot read: ") + std::strerror(errno);
  const std::string not_one = std::string(", not ") + kind.what;
  if (S_ISDIR(info.st_mode)) return "is a directory" + not_one;
  if (S_ISCHR(info.st_mode) || S_ISBLK(info.st_mode)) return "is a device" + not_one;
  if (S_ISSOCK(info.st_mode)) return "is a socket" + not_one;
  text.clear();
  char buffer[1 << 16];
  for (;;) {
    const ssize_t n = ::read(fd, buffer, sizeof buffer);
    if (n < 0) {
      if (errno == EINTR) continue;
      return std::string("cannot read: ") + std::strerror(errno);
    }
    if (n == 0) break;
    text.append(buffer, static_cast<std::size_t>(n));
    if (text.size() > kind.max_bytes) return std::string("larger than ") + kind.max_text + not_one;
  }
  if (text.find('\0') != std::string::npos) return std::string("contains NUL bytes, not ") + kind.text_kind;
  return std::nullopt;
}

namespace {

std::string describe(const toml::source_region& where) {
  std::ostringstream os;
  os << "line " << where.begin.line;
  return os.str();
}

using I = IdentifiedModel;

// The numeric keys of [identified]: the six the identification is (value and standard error of
// omega, zeta and gain) are required. Each is finite; some are >= 0, omega and zeta > 0 (the
// robust set is a percentage of them).
enum class Sign { any, non_negative, positive };
struct IdentifiedField {
  const char* key;
  double I::*member;
  bool required;
  Sign sign;
};
const std::array<IdentifiedField, 22> kIdentifiedFields{{
    {"omega_rad_s", &I::omega_rad_s, true, Sign::positive},
    {"omega_rad_s_stderr", &I::omega_rad_s_stderr, true, Sign::non_negative},
    {"zeta", &I::zeta, true, Sign::positive},
    {"zeta_stderr", &I::zeta_stderr, true, Sign::non_negative},
    {"gain_m_per_duty", &I::gain_m_per_duty, true, Sign::any},
    {"gain_m_per_duty_stderr", &I::gain_m_per_duty_stderr, true, Sign::non_negative},
    {"offset_m", &I::offset_m, false, Sign::any},
    {"offset_m_stderr", &I::offset_m_stderr, false, Sign::non_negative},
    {"dead_band_m", &I::dead_band_m, false, Sign::non_negative},
    {"omega_rad_s_systematic", &I::omega_rad_s_systematic, false, Sign::non_negative},
    {"zeta_systematic", &I::zeta_systematic, false, Sign::non_negative},
    {"gain_m_per_duty_systematic", &I::gain_m_per_duty_systematic, false, Sign::non_negative},
    {"coil_tau_s", &I::coil_tau_s, false, Sign::non_negative},
    {"coil_tau_s_stderr", &I::coil_tau_s_stderr, false, Sign::non_negative},
    {"correlation_omega_zeta", &I::correlation_omega_zeta, false, Sign::any},
    {"correlation_omega_gain", &I::correlation_omega_gain, false, Sign::any},
    {"correlation_zeta_gain", &I::correlation_zeta_gain, false, Sign::any},
    {"t_quantile", &I::t_quantile, false, Sign::non_negative},
    {"rms_residual_m", &I::rms_residual_m, false, Sign::non_negative},
    {"residual_lag1", &I::residual_lag1, false, Sign::any},
    {"samples", &I::samples, false, Sign::non_negative},
    {"sample_interval_s", &I::sample_interval_s, false, Sign::non_negative},
}};

std::optional<std::string> read_identified(const toml::table& table, IdentifiedModel& out) {
  IdentifiedModel read;
  for (const auto& [name, node] : table) {
    const std::string key{name.str()};
    if (key == "source_csv" || key == "method") {
      if (!node.is_string()) return describe(node.source()) + ": identified." + key + " must be a string";
      (key == "source_csv" ? read.source_csv : read.method) = node.value<std::string>().value_or("");
      continue;
    }
    const IdentifiedField* field = nullptr;
    for (const IdentifiedField& f : kIdentifiedFields) {
      if (key == f.key) field = &f;
    }
    if (field == nullptr) {
      std::string known = "source_csv, method";
      for (const IdentifiedField& f : kIdentifiedFields) known += std::string(", ") + f.key;
      return describe(node.source()) + ": unknown key identified." + key + " (known: " + known + ")";
    }
    if (!node.is_number()) return describe(node.source()) + ": identified." + key + " must be a number";
    const double value = node.value<double>().value_or(0.0);
    const bool bad_sign =
        (field->sign == Sign::non_negative && value < 0.0) || (field->sign == Sign::positive && value <= 0.0);
    if (!std::isfinite(value) || bad_sign)
      return describe(node.source()) + ": identified." + key + ": must be a finite number" +
             (field->sign == Sign::non_negative ? " >= 0"
              : field->sign == Sign::positive   ? " > 0"
                                                : "") +
             " (got " + format_value(value) + ")";
    read.*(field->member) = value;
  }
  for (const IdentifiedField& f : kIdentifiedFields) {
    if (f.required && !table.contains(f.key)) return std::string("[identified] lacks ") + f.key;
  }
  out = read;
  return std::nullopt;
}

// A TOML basic string: quotes, backslashes and control characters escaped.
std::string toml_string(const std::string& text) {
  std::string out = "\"";
  for (const char ch : text) {
    const auto byte = static_cast<unsigned char>(ch);
    if (ch == '"' || ch == '\\') {
      out += '\\';
      out += ch;
    } else if (byte < 0x20 || byte == 0x7f) {
      char code[8];
      std::snprintf(code, sizeof code, "\\u%04x", byte);
      out += code;
    } else {
      out += ch;
    }
  }
  return out + "\"";
}

// The shortest of 15..17 significant digits that reads back as the same double (0.01, not
// 0.01000000000000000021).
std::string exact(double value) {
  char text[40];
  for (int digits = 15; digits <= 17; ++digits) {
    std::snprintf(text, sizeof text, "%.*g", digits, value);
    if (std::strtod(text, nullptr) == value) break;
  }
  std::string out = text;
  // A TOML float needs a '.' or an exponent; "12" would read back as an integer (still a number).
  if (out.find_first_of(".eEn") == std::string::npos) out += ".0";
  return out;
}

}  // namespace

std::span<const PlantField> plant_fields() { return kFields; }

std::optional<std::string> check_plant_value(const PlantField& field, double value) {
  const bool finite = std::isfinite(value);
  switch (field.bound) {
    case Bound::positive:
      if (finite && value > 0.0) return std::nullopt;
      return std::string("must be > 0 ") + field.unit + " (got " + format_value(value) + ")";
    case Bound::non_negative:
      if (finite && value >= 0.0) return std::nullopt;
      return std::string("must be >= 0 ") + field.unit + " (got " + format_value(value) + ")";
    case Bound::finite:
      if (finite) return std::nullopt;
      return std::string("must be a finite number of ") + field.unit + " (got " + format_value(value) + ")";
  }
  return std::nullopt;
}

std::optional<std::string> read_plant_file(const std::string& path, host::PlantParams& plant,
                                           std::optional<IdentifiedModel>* identified) {
  std::string text;
  if (auto bad = read_text_file(path, {"a plant file", "a TOML text file", kMaxFileBytes, "1 MiB"}, text))
    return bad;
  toml::table doc;
  try {
    doc = toml::parse(text, path);
  } catch (const toml::parse_error& e) {
    std::string what{e.description()};
    if (e.source().begin.line > 0) what = describe(e.source()) + ": " + what;
    return what;
  }
  // Only the [plant] table and the identification's: anything else is more likely a typo than
  // something to ignore.
  for (const auto& [name, node] : doc) {
    if (name.str() != "plant" && name.str() != "identified")
      return describe(node.source()) + ": unknown top-level key '" + std::string(name.str()) +
             "' (expected a [plant] table and optionally an [identified] table)";
  }
  std::optional<IdentifiedModel> model;
  if (doc.contains("identified")) {
    const toml::table* table = doc["identified"].as_table();
    if (table == nullptr) return "'identified' must be a table ([identified])";
    model.emplace();
    if (auto bad = read_identified(*table, *model)) return bad;
  }
  const toml::table* table = doc["plant"].as_table();
  if (table == nullptr) {
    if (doc.contains("plant")) return "'plant' must be a table ([plant])";
    return text.find_first_not_of(" \t\r\n") == std::string::npos ? "empty file (expected a [plant] table)"
                                                                  : "no [plant] table";
  }
  host::PlantParams read = plant;
  for (const auto& [name, node] : *table) {
    const PlantField* field = nullptr;
    for (const PlantField& f : kFields) {
      if (name.str() == f.key) field = &f;
    }
    if (field == nullptr) {
      std::string known;
      for (const PlantField& f : kFields) known += std::string(known.empty() ? "" : ", ") + f.key;
      return describe(node.source()) + ": unknown key plant." + std::string(name.str()) +
             " (known: " + known + ")";
    }
    // Integers are accepted as numbers (supply_v = 12); booleans and strings are not.
    if (!node.is_number()) return describe(node.source()) + ": plant." + field->key + " must be a number";
    const double value = node.value<double>().value_or(0.0);
    if (auto bad = check_plant_value(*field, value))
      return describe(node.source()) + ": plant." + field->key + ": " + *bad;
    read.*(field->member) = value;
  }
  plant = read;
  if (identified != nullptr) *identified = model;
  return std::nullopt;
}

std::string plant_file_text(const host::PlantParams& plant, const IdentifiedModel* identified,
                            const std::string& comment) {
  std::string out;
  std::size_t begin = 0;
  while (begin < comment.size()) {
    const std::size_t nl = comment.find('\n', begin);
    const std::string line = comment.substr(begin, nl == std::string::npos ? nl : nl - begin);
    out += line.empty() ? "#\n" : "# " + line + "\n";
    if (nl == std::string::npos) break;
    begin = nl + 1;
  }
  out += "[plant]\n";
  for (const PlantField& f : kFields) out += std::string(f.key) + " = " + exact(plant.*(f.member)) + "\n";
  if (identified != nullptr) {
    out += "\n[identified]\n";
    out += "source_csv = " + toml_string(identified->source_csv) + "\n";
    out += "method = " + toml_string(identified->method) + "\n";
    for (const IdentifiedField& f : kIdentifiedFields)
      out += std::string(f.key) + " = " + exact(identified->*(f.member)) + "\n";
  }
  return out;
}

}  // namespace ldm::sim::cli
