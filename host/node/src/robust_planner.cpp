#include "ldm/node/robust_planner.hpp"

#include <sys/resource.h>
#include <sys/syscall.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <exception>
#include <utility>

namespace ldm::node {

robust::RobustRequest robust_request(const can::RobustAsk& ask) {
  robust::RobustRequest r;
  r.omega_rad_s = static_cast<double>(ask.model.omega_urad_s) * 1e-6;
  r.zeta = static_cast<double>(ask.model.zeta_ppm) * 1e-6;
  r.gain_m_per_duty = static_cast<double>(ask.model.gain_nm_per_duty) * 1e-9;
  r.omega_pct = ask.omega_pct;
  r.zeta_pct = ask.zeta_pct;
  r.duty_limit = static_cast<double>(ask.limit.q16()) / Duty::kOne;
  r.tick_s = static_cast<double>(ask.model.tick_us) * 1e-6;
  r.start_m = static_cast<double>(ask.start.nm()) * 1e-9;
  r.target_m = static_cast<double>(ask.target.nm()) * 1e-9;
  if (ask.curve != nullptr) {
    // The move mapped as plan_on_curve maps it: onto the line of the model's gain through the
    // curve's duties of the start and of the target's hold (the planner's linear model is
    // invariant under that scaling), so the profile ends on the curve's hold.
    r.start_m = r.gain_m_per_duty * static_cast<double>(ask.curve->duty_q30(ask.start.nm())) / (1ll << 30);
    r.target_m = r.gain_m_per_duty * static_cast<double>(ask.curve->hold_q16(ask.target.nm())) / Duty::kOne;
  }
  r.max_stages = Profile::kCapacity;
  return r;
}

namespace {
// The Q16 hold of the ask's target (the curve's, or target / gain), before the limit's check.
double hold_q16(const can::RobustAsk& ask) {
  if (ask.curve != nullptr) return static_cast<double>(ask.curve->hold_q16(ask.target.nm()));
  return static_cast<double>(ask.target.nm()) / ask.model.gain_nm_per_duty * Duty::kOne;
}
}  // namespace

can::RobustAnswer robust_answer(const can::RobustAsk& ask, const robust::RobustPlan& plan) {
  can::RobustAnswer a;
  if (!plan.ok) {
    if (!plan.bad_input) {
      a.reason = can::Reason::plan_failed;
      a.detail = can::kRobustPlannerFailed;
    } else if (std::abs(hold_q16(ask)) >= ask.limit.q16()) {
      a.reason = can::Reason::not_holdable;
      a.detail = static_cast<std::uint16_t>(PlanError::target_not_holdable);
    } else {
      a.reason = can::Reason::infeasible;
    }
    return a;
  }
  if (plan.stages.empty() || plan.stages.size() > Profile::kCapacity) {
    a.reason = can::Reason::plan_failed;
    a.detail = can::kRobustPlannerFailed;
    return a;
  }
  for (std::size_t i = 0; i < plan.stages.size(); ++i) {
    const robust::StagedStage& s = plan.stages[i];
    const bool last = i + 1 == plan.stages.size();
    const double q = std::round(s.duty * Duty::kOne);
    if (!std::isfinite(q) || std::abs(q) > Duty::kOne || (!last && s.ticks == 0)) {
      a.profile = Profile{};
      a.reason = can::Reason::plan_failed;
      a.detail = can::kRobustPlannerFailed;
      return a;
    }
    const Duty d = Duty::from_q16(static_cast<std::int32_t>(q)).clamped(ask.limit);
    (void)a.profile.push(d, last ? Ticks{0} : Ticks{s.ticks});
  }
  return a;
}

ThreadedRobustPlanner::ThreadedRobustPlanner() : ThreadedRobustPlanner(robust::plan_robust) {}

ThreadedRobustPlanner::ThreadedRobustPlanner(Solve solve, Log log)
    : solve_{std::move(solve)}, log_{std::move(log)} {
  worker_ = std::thread{[this] { run(); }};
}

ThreadedRobustPlanner::~ThreadedRobustPlanner() {
  {
    std::lock_guard<std::mutex> lock{mutex_};
    stop_ = true;
    queued_.reset();
  }
  wake_.notify_all();
  if (worker_.joinable()) worker_.join();
}

void ThreadedRobustPlanner::set_log(Log log) {
  std::lock_guard<std::mutex> lock{mutex_};
  log_ = std::move(log);
}

can::RobustState ThreadedRobustPlanner::ask(const can::RobustAsk& ask, can::RobustAnswer&) {
  {
    std::lock_guard<std::mutex> lock{mutex_};
    latest_ = ++serial_;
    if (queued_) ++dropped_;  // replaced before the worker started it
    if (answer_) ++dropped_;  // answered, not yet collected
    queued_ = ask;
    // The ask's curve copied here, in the node's context: the node may install another table
    // (and later refill this one) while the worker still solves a cancelled ask.
    if (ask.curve != nullptr) queued_curve_ = *ask.curve;
    queued_serial_ = latest_;
    answer_.reset();
  }
  wake_.notify_one();
  return can::RobustState::pending;
}

can::RobustState ThreadedRobustPlanner::collect(can::RobustAnswer& out) {
  std::lock_guard<std::mutex> lock{mutex_};
  if (latest_ == 0) {  // nothing asked (the node does not call it then)
    out.reason = can::Reason::plan_failed;
    out.detail = can::kRobustPlannerFailed;
    return can::RobustState::refused;
  }
  if (!answer_ || answer_serial_ != latest_) return can::RobustState::pending;
  out = *answer_;
  answer_.reset();
  latest_ = 0;
  return out.reason == can::Reason::none ? can::RobustState::planned : can::RobustState::refused;
}

void ThreadedRobustPlanner::cancel() {
  std::lock_guard<std::mutex> lock{mutex_};
  if (queued_) ++dropped_;  // never started
  if (answer_) ++dropped_;  // answered, not yet collected
  queued_.reset();
  answer_.reset();
  latest_ = 0;
}

std::uint64_t ThreadedRobustPlanner::solved() const {
  std::lock_guard<std::mutex> lock{mutex_};
  return solved_;
}
std::uint64_t ThreadedRobustPlanner::dropped() const {
  std::lock_guard<std::mutex> lock{mutex_};
  return dropped_;
}

void ThreadedRobustPlanner::run() {
  // Below the main loop and the tick thread (when that one is not SCHED_FIFO anyway): nice 10,
  // this thread only (Linux's nice is per thread). Raising one's nice needs no permission.
  (void)setpriority(PRIO_PROCESS, static_cast<id_t>(syscall(SYS_gettid)), kWorkerNice);
  std::unique_lock<std::mutex> lock{mutex_};
  for (;;) {
    wake_.wait(lock, [this] { return stop_ || queued_.has_value(); });
    if (stop_) {
      lock.unlock();
      robust::release_thread_solver();  // the solver's per-thread state (GLPK's environment)
      return;
    }
    can::RobustAsk ask = *queued_;
    const std::optional<Curve> curve = ask.curve != nullptr ? queued_curve_ : std::nullopt;
    ask.curve = curve ? &*curve : nullptr;
    const std::uint64_t serial = queued_serial_;
    queued_.reset();
    const Solve solve = solve_;
    lock.unlock();
    // No lock while it solves: the main loop asks, collects and cancels meanwhile.
    robust::RobustPlan plan;
    try {
      plan = solve(robust_request(ask));
    } catch (const std::exception& e) {
      plan = robust::RobustPlan{};
      plan.error = std::string("the robust planner failed: ") + e.what();
    }
    const can::RobustAnswer answer = robust_answer(ask, plan);
    lock.lock();
    ++solved_;
    const bool wanted = serial == latest_;
    if (wanted) {
      answer_ = answer;
      answer_serial_ = serial;
    } else {
      ++dropped_;
    }
    if (log_) {
      char line[320];
      if (plan.ok)
        std::snprintf(line, sizeof line,
                      "robust plan to %.3f mm (omega +-%u %%, zeta +-%u %%): %zu stages, settles in %.2f ms "
                      "(design set), solved in %.3f s (%zu LPs)%s",
                      ask.target.nm() * 1e-6, static_cast<unsigned>(ask.omega_pct),
                      static_cast<unsigned>(ask.zeta_pct), plan.stages.size(), plan.settle_s * 1e3,
                      plan.solve_time_s, plan.lp_solves, wanted ? "" : "; replaced meanwhile, dropped");
      else
        std::snprintf(line, sizeof line, "robust plan to %.3f mm refused (%s): %s%s", ask.target.nm() * 1e-6,
                      can::name_of(can::kReasonNames, static_cast<std::int64_t>(answer.reason)),
                      plan.error.c_str(), wanted ? "" : "; replaced meanwhile, dropped");
      const Log log = log_;
      lock.unlock();
      log(line);
      lock.lock();
    }
  }
}

}  // namespace ldm::node
