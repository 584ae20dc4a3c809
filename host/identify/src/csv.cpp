// ldm-sim's CSV into a Recording: the columns found by name in the header, every field a finite
// number, the duty of each line moved to the interval it was applied over.
#include <charconv>
#include <cmath>
#include <system_error>

#include "common.hpp"
#include "ldm/identify/current.hpp"
#include "ldm/identify/identify.hpp"

namespace ldm::identify {
namespace {

std::string_view trim(std::string_view s) {
  while (!s.empty() && (s.front() == ' ' || s.front() == '\t')) s.remove_prefix(1);
  while (!s.empty() && (s.back() == ' ' || s.back() == '\t' || s.back() == '\r')) s.remove_suffix(1);
  return s;
}

std::vector<std::string_view> fields_of(std::string_view line) {
  std::vector<std::string_view> out;
  std::size_t begin = 0;
  for (;;) {
    const std::size_t comma = line.find(',', begin);
    out.push_back(trim(line.substr(begin, comma == std::string_view::npos ? line.npos : comma - begin)));
    if (comma == std::string_view::npos) break;
    begin = comma + 1;
  }
  return out;
}

// A number taking the whole field; nan and inf are parsed (and refused by the caller by name).
bool parse_field(std::string_view text, double& value) {
  if (!text.empty() && text.front() == '+') text.remove_prefix(1);
  if (text.empty()) return false;
  const auto [end, ec] = std::from_chars(text.data(), text.data() + text.size(), value);
  return ec == std::errc{} && end == text.data() + text.size();
}

// At most 40 characters of a field, for messages.
std::string shown(std::string_view text) {
  return text.size() <= 40 ? std::string(text) : std::string(text.substr(0, 40)) + "...";
}

}  // namespace

namespace detail {

std::string parse_series_csv(std::string_view text, const char* signal_name, std::vector<double>& t_s,
                             std::vector<double>& duty, std::vector<double>& signal, double& duty_before,
                             std::size_t& first_line) {
  std::vector<std::string_view> lines;
  std::size_t begin = 0;
  while (begin < text.size()) {
    const std::size_t nl = text.find('\n', begin);
    lines.push_back(text.substr(begin, nl == std::string_view::npos ? text.npos : nl - begin));
    if (nl == std::string_view::npos) break;
    begin = nl + 1;
  }
  // Blank lines at the end (an editor's) are no samples.
  while (!lines.empty() && trim(lines.back()).empty()) lines.pop_back();
  const std::string needs = std::string("t_s, duty and ") + signal_name;
  if (lines.empty()) return "empty file (expected a header naming " + needs + ", and samples)";
  const std::vector<std::string_view> header = fields_of(lines[0]);
  const char* const needed[] = {"t_s", "duty", signal_name};
  std::size_t column[3] = {0, 0, 0};
  for (std::size_t c = 0; c < 3; ++c) {
    std::size_t found = header.size();
    for (std::size_t i = 0; i < header.size(); ++i) {
      if (header[i] != needed[c]) continue;
      if (found != header.size()) return std::string("line 1: column '") + needed[c] + "' appears twice";
      found = i;
    }
    if (found == header.size())
      return std::string("line 1: no column '") + needed[c] + "' in the header '" + shown(trim(lines[0])) +
             "' (needs " + needs + "; other columns are ignored)";
    column[c] = found;
  }
  std::vector<double> times, signals, duty_of_line;
  for (std::size_t l = 1; l < lines.size(); ++l) {
    const std::string line_name = "line " + std::to_string(l + 1);
    if (trim(lines[l]).empty()) return line_name + " is empty";
    const std::vector<std::string_view> fields = fields_of(lines[l]);
    if (fields.size() != header.size())
      return line_name + ": " + std::to_string(fields.size()) + (fields.size() == 1 ? " field" : " fields") +
             ", the header has " + std::to_string(header.size());
    double values[3] = {0.0, 0.0, 0.0};
    for (std::size_t c = 0; c < 3; ++c) {
      const std::string_view field = fields[column[c]];
      if (!parse_field(field, values[c]))
        return line_name + ": " + needed[c] + " '" + shown(field) + "' is not a number";
      if (!std::isfinite(values[c]))
        return line_name + ": " + needed[c] + " '" + shown(field) + "' is not a finite number";
    }
    times.push_back(values[0]);
    duty_of_line.push_back(values[1]);
    signals.push_back(values[2]);
  }
  if (times.empty()) return "no samples after the header";
  // Line k + 1's duty was applied over [t_k, t_k+1); the first line's held the coil before.
  duty_before = duty_of_line.front();
  duty.assign(duty_of_line.begin() + 1, duty_of_line.end());
  duty.push_back(duty_of_line.back());  // after the last sample: not used
  t_s = std::move(times);
  signal = std::move(signals);
  first_line = 2;
  return {};
}

}  // namespace detail

std::string parse_csv(std::string_view text, Recording& out) {
  Recording r;
  std::string bad = detail::parse_series_csv(text, "x_m", r.t_s, r.duty, r.x_m, r.duty_before, r.first_line);
  if (bad.empty()) out = std::move(r);
  return bad;
}

std::string parse_current_csv(std::string_view text, CurrentRecording& out, const char* column) {
  CurrentRecording r;
  std::string bad =
      detail::parse_series_csv(text, column, r.t_s, r.duty, r.current_a, r.duty_before, r.first_line);
  if (bad.empty()) out = std::move(r);
  return bad;
}

}  // namespace ldm::identify
