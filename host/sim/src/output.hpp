// What ldm-sim writes: the samples as CSV, the metrics of the last move, the JSON report and the
// human-readable summary.
#pragma once

#include <filesystem>
#include <nlohmann/json.hpp>
#include <optional>
#include <span>
#include <string>

#include "ldm/host/metrics.hpp"
#include "ldm/sim/runner.hpp"
#include "options.hpp"

namespace ldm::sim::cli {

// Metrics of the last commanded move: from its command time, start = the plant position then,
// target = its target. NaN figures where the run does not define them.
host::StepMetrics last_move_metrics(const RunResult& result);

// Writes `t_s,x_m,v_mps,duty,current_a`, one row per sample. The reason on failure.
std::optional<std::string> write_csv(const std::filesystem::path& path, std::span<const Sample> samples);

// Stages as [{"duty_pct", "duration_s"}], the hold last with duration 0.
nlohmann::json stages_json(const std::vector<StageSpec>& stages);

nlohmann::json json_report(const SimOptions& options, const RunResult& result,
                           const host::StepMetrics& metrics);
std::string summary_text(const SimOptions& options, const RunResult& result,
                         const host::StepMetrics& metrics);

}  // namespace ldm::sim::cli
