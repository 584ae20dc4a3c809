// Text helpers the programs' command lines share (ldm-sim, ldmctl, ldm-node): numbers that must
// take the whole argument, and values shown as given.
#pragma once

#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <optional>
#include <string>
#include <string_view>
#include <system_error>

namespace ldm::host::text {

// Without leading and trailing blanks (spaces, tabs).
inline std::string_view trim(std::string_view s) {
  while (!s.empty() && (s.front() == ' ' || s.front() == '\t')) s.remove_prefix(1);
  while (!s.empty() && (s.back() == ' ' || s.back() == '\t')) s.remove_suffix(1);
  return s;
}

// Without a leading '+' (not "+-").
inline std::string_view unplussed(std::string_view s) {
  if (s.size() > 1 && s.front() == '+' && s[1] != '-') s.remove_prefix(1);
  return s;
}

// A finite decimal number taking the whole (trimmed) text; a leading '+' is allowed.
inline std::optional<double> parse_number(std::string_view text) {
  text = unplussed(trim(text));
  if (text.empty()) return std::nullopt;
  double value = 0.0;
  const auto [end, ec] = std::from_chars(text.data(), text.data() + text.size(), value);
  if (ec != std::errc{} || end != text.data() + text.size() || !std::isfinite(value)) return std::nullopt;
  return value;
}

// A decimal integer taking the whole (trimmed) text; a leading '+' is allowed.
inline std::optional<std::int64_t> parse_integer(std::string_view text) {
  text = unplussed(trim(text));
  if (text.empty()) return std::nullopt;
  std::int64_t value = 0;
  const auto [end, ec] = std::from_chars(text.data(), text.data() + text.size(), value);
  if (ec != std::errc{} || end != text.data() + text.size()) return std::nullopt;
  return value;
}

// Ten significant digits: a message must show the value given (199999.9, not 200000).
inline std::string fmt(double value) {
  char out[32];
  std::snprintf(out, sizeof out, "%.10g", value);
  return out;
}

}  // namespace ldm::host::text
