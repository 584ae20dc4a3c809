// ldm-node's command line: CLI11 collects the flags as text; the checks turn them into Options,
// or a help text, or the one-line message that names what is wrong.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "ldm/sim/runner.hpp"

namespace ldm::node {

struct Options {
  std::string interface;    // empty: none (then socket_path is set)
  std::string socket_path;  // empty: none
  std::optional<int> node;  // --node: overrides the params file's node_id
  std::string plant_file;   // empty: the default plant
  std::string params_file;  // empty: no store (SaveParams fails), defaults
  std::optional<std::uint32_t> tick_us;
  std::optional<double> duration_s;
  std::string state_out;  // empty: none
  bool quiet = false;
  // The current sense the calibration recording reads (hal::FakeCurrentSense on the plant's coil
  // current): bits, the span of its codes (bipolar: the zero code at mid-scale), its noise.
  int adc_bits = 12;
  std::int32_t adc_span_ma = 8192;
  double current_noise_a = 0.0;
  std::uint64_t current_seed = 1;
  // --curve: the firmware's static curve (AppConfig::curve), as ldm-sim's --curve; empty: the
  // model's linear gain.
  std::vector<sim::CurvePointSpec> curve;
};

struct ParseResult {
  // -1: run with `options`; 0: print `text` on stdout and exit 0 (--help, --version); 2: print
  // `text` (one line, "ldm-node: ...") on stderr and exit 2.
  int exit_status = -1;
  std::string text;
  Options options;
};

ParseResult parse(int argc, const char* const* argv);

}  // namespace ldm::node
