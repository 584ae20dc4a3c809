// The parameter store of ldm-node and ldmd: the node's parameters (can::NodeParams) in a small TOML file, one
// key per parameter named as in can::kParams (omega_urad_s = 41265760, ...), integers in the
// wire's units. With SaveParams the node's installed static curve too (an upload over CAN, or the
// start-up table), as curve_duty_q16 = [...] and curve_rest_nm = [...]: the points exactly as the
// firmware holds them; no keys when the node has none (then --curve or [model] curve applies at
// the next start, else the saved table takes precedence over them). A node that has none where a
// start-up table was configured (set_configured_curve: the table was cleared over CAN) saves the
// clear, as empty arrays: at the next start it has no table, over --curve / [model] curve.
//
// Loading: a missing file is no error (the node starts from its defaults); a file that is there
// must be readable and valid: a TOML syntax error, an unknown key, a value that is not an
// integer or is outside its range is one message naming the file and the line.
//
// Saving (can::ParamStore, for SaveParams) is atomic: the text goes to FILE.tmp, which is
// fsync'd and renamed over FILE, then FILE's directory is fsync'd. A crash at any point leaves
// FILE either as it was or as saved, never partly written; a FILE.tmp left over by a crash is
// ignored by load() and overwritten by the next save().
#pragma once

#include <array>
#include <cstdint>
#include <cstdio>
#include <optional>
#include <string>

#include "ldm/can_node.hpp"

namespace ldm::node {

// Which parameters a file gave, indexed by can::Param.
struct ParamsGiven {
  std::array<bool, 10> given{};
  bool has(can::Param p) const { return given[static_cast<std::size_t>(p)]; }
  void set(can::Param p) { given[static_cast<std::size_t>(p)] = true; }
};

class ParamFile {
 public:
  // save()'s codes (the Error frame's detail for a failed SaveParams).
  enum Code : std::uint16_t {
    kOk = 0,
    kNoFile = 1,   // no --params file: nowhere to save
    kInvalid = 2,  // a value out of its range: not written
    kCreate = 3,   // FILE.tmp cannot be created
    kWrite = 4,    // writing FILE.tmp failed (a full disk, ...)
    kSync = 5,     // fsync of FILE.tmp failed
    kRename = 6,   // FILE.tmp cannot be renamed over FILE
    kSyncDir = 7,  // the rename is done but the directory's fsync failed
  };

  // `path` empty: no file (load() finds nothing, save() fails with kNoFile). `report`: where a
  // failed save() prints its reason, one line "PROGRAM: SaveParams: ..." (nullptr: nowhere).
  explicit ParamFile(std::string path, std::FILE* report = stderr, std::string program = "ldm-node");

  const std::string& path() const { return path_; }
  std::string temp_path() const { return path_ + ".tmp"; }

  // Reads the file over `params` (each key given replaces its field, marked in `given`).
  // Returns the message "FILE: line N: ..." (or "FILE: ..." without a line) when the file is
  // there but unreadable or invalid; nothing when it was read or is missing (`found` says which).
  // `curve` (when not nullptr): the saved static curve, or nothing when the file has none (a
  // table the firmware would refuse is a message like any invalid value).
  // `cleared` (when not nullptr): whether the file saved a clear (empty arrays; `curve` is then
  // nothing too).
  std::optional<std::string> load(can::NodeParams& params, ParamsGiven& given, bool& found,
                                  std::optional<Curve>* curve = nullptr, bool* cleared = nullptr) const;

  // Whether the node was started with a table of its own configuration (--curve, [model] curve):
  // then a save() without a curve records the clear.
  void set_configured_curve(bool configured) { configured_curve_ = configured; }

  // can::ParamStore: writes every parameter atomically (above). 0, or a Code; the reason is
  // printed to `report` and kept in last_error().
  std::uint16_t save(const can::NodeParams& params) { return save(params, nullptr); }
  // The same with the node's static curve (nullptr: none; can::Node passes App::curve()).
  std::uint16_t save(const can::NodeParams& params, const Curve* curve);
  const std::string& last_error() const { return last_error_; }
  std::uint32_t saves() const { return saves_; }

 private:
  std::uint16_t fail(Code code, const std::string& why);

  std::string path_;
  std::FILE* report_;
  std::string program_;
  std::string last_error_;
  std::uint32_t saves_ = 0;
  bool configured_curve_ = false;
};

static_assert(can::ParamStore<ParamFile>);

// The file's text for `params` (what save() writes).
std::string format_params(const can::NodeParams& params, const Curve* curve = nullptr, bool cleared = false);

// The firmware's model for the parameters' calibration and tick (ldm-node, ldmd), and the
// message for one it cannot run ("the calibration (omega_urad_s ..., tick_us ...) is no model the
// firmware can run: WHY").
inline Expected<Model, ModelError> model_for(const can::NodeParams& p) {
  return make_model(ModelSpec{static_cast<std::uint32_t>(p.omega_urad_s),
                              static_cast<std::uint32_t>(p.zeta_ppm), p.gain_nm_per_duty,
                              static_cast<std::uint32_t>(p.tick_us)});
}
std::string model_error_text(const can::NodeParams& p, ModelError e);

}  // namespace ldm::node
