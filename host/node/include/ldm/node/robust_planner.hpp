// The robust profile's planner on the host (ldm-node, ldmd): the CAN node's RobustPlanner hook
// (can_node.hpp) over ldm::robust::plan_robust (host/robust: a minimax LP, GLPK), run on a worker
// thread of its own so the LP (tens of milliseconds to about a second) never holds up the main
// loop, which reads the bus and feeds the App's planner, nor the real-time tick thread, which
// never sees it.
//
// Hand-over: the node's main loop calls ask(), collect() and cancel() (one thread); the worker
// solves one ask at a time, at nice 10. Under one mutex: the latest ask (a serial and its request) for the
// worker, and the answer with the serial it belongs to for collect(). ask() replaces an ask the
// worker has not started; one it is solving runs to its end (the LP cannot be interrupted) and its
// answer is dropped, since its serial is no longer the latest. The worker holds no lock while it
// solves.
#pragma once

#include <condition_variable>
#include <cstdint>
#include <functional>
#include <mutex>
#include <optional>
#include <string>
#include <thread>

#include "ldm/can_node.hpp"
#include "ldm/robust/staged.hpp"

namespace ldm::node {

// The request of an ask (SI units: the model, the limit, the rest it starts from, the target, the
// set; max_stages the firmware's Profile::kCapacity). With the ask's curve, the start and the
// target mapped onto the model's line as plan_on_curve maps them (gain x the curve's duty).
robust::RobustRequest robust_request(const can::RobustAsk& ask);
// A plan's answer: the stages as a Profile (duties rounded to Q16, within the limit; the last
// holds), or the refusal: infeasible for bad input (no staged profile settles the set),
// not_holdable for a target beyond the limit (its hold by the ask's curve, if any), plan_failed
// 256 for a solver failure.
can::RobustAnswer robust_answer(const can::RobustAsk& ask, const robust::RobustPlan& plan);

class ThreadedRobustPlanner {
 public:
  static constexpr bool kSupported = true;
  // The worker's nice value: the LP yields the processor to the loops that must keep time.
  static constexpr int kWorkerNice = 10;
  // The plan of one request (plan_robust; a test passes a stand-in).
  using Solve = std::function<robust::RobustPlan(const robust::RobustRequest&)>;
  // One line per plan made (for the program's log, from the worker thread): may be empty.
  using Log = std::function<void(const std::string&)>;

  ThreadedRobustPlanner();
  explicit ThreadedRobustPlanner(Solve solve, Log log = {});
  ~ThreadedRobustPlanner();  // waits for a plan in progress, then joins
  ThreadedRobustPlanner(const ThreadedRobustPlanner&) = delete;
  ThreadedRobustPlanner& operator=(const ThreadedRobustPlanner&) = delete;

  void set_log(Log log);  // before the first ask

  // The node's main loop (can::RobustPlanner).
  can::RobustState ask(const can::RobustAsk& ask, can::RobustAnswer& out);
  can::RobustState collect(can::RobustAnswer& out);
  void cancel();

  // Any thread: asks solved, and answers dropped (their ask replaced or cancelled meanwhile).
  std::uint64_t solved() const;
  std::uint64_t dropped() const;

 private:
  void run();

  Solve solve_;
  Log log_;
  mutable std::mutex mutex_;
  std::condition_variable wake_;
  // Under mutex_:
  std::uint64_t latest_ = 0;              // serial of the latest ask (0: none, or cancelled)
  std::optional<can::RobustAsk> queued_;  // not yet started by the worker
  std::optional<Curve> queued_curve_;     // its curve (the ask's points to this copy for the worker)
  std::uint64_t queued_serial_ = 0;
  std::optional<can::RobustAnswer> answer_;  // the answer of answer_serial_
  std::uint64_t answer_serial_ = 0;
  std::uint64_t solved_ = 0, dropped_ = 0;
  bool stop_ = false;
  std::uint64_t serial_ = 0;  // main loop: the last serial given
  std::thread worker_;        // last: started once the rest is built
};
static_assert(can::RobustPlanner<ThreadedRobustPlanner>);

}  // namespace ldm::node
