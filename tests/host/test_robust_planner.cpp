// The robust profile's host planner (host/node: ldm/node/robust_planner.hpp), the CAN node's
// RobustPlanner hook for ldm-node and ldmd: the conversion of an ask to host/robust's request and
// of its plan to the node's answer; the worker thread's hand-over (an answer only for the latest
// ask, never for one replaced or cancelled, a destructor that waits for the solve in progress);
// and the node on real threads (the real-time tick loop, the main loop, the planner's worker)
// while a slow plan is computed: the ticks and the main loop run on, the node answers at once,
// then the plan plays. Also built under ThreadSanitizer (the tsan preset): what the worker and
// the main loop share is checked there.
#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <cstdio>
#include <memory>
#include <mutex>
#include <thread>
#include <vector>

#include "ldm/app.hpp"
#include "ldm/can_node.hpp"
#include "ldm/hal/fake_can.hpp"
#include "ldm/host/plant.hpp"
#include "ldm/node/robust_planner.hpp"
#include "ldm/node/sim_board.hpp"
#include "ldm/runtime/tick_loop.hpp"
#include "ldm/sim/runner.hpp"

namespace {

using namespace ldm;
using Clock = std::chrono::steady_clock;
using hal::CanFrame;

can::RobustAsk ask_for(std::int32_t target_nm, std::int32_t start_nm = 0) {
  can::RobustAsk a;
  a.model = ModelSpec{41'270'000, 790'000, 66'666'667, 100};
  a.limit = Duty::from_centi_pct(5797);
  a.start = PositionNm{start_nm};
  a.target = PositionNm{target_nm};
  a.omega_pct = 10;
  a.zeta_pct = 5;
  return a;
}

// A plan of stages (duty, ticks) that ends holding the request's target.
robust::RobustPlan plan_of(const robust::RobustRequest& rq, std::vector<robust::StagedStage> before) {
  robust::RobustPlan p;
  p.ok = true;
  p.stages = std::move(before);
  p.stages.push_back({rq.target_m / rq.gain_m_per_duty, 0});
  return p;
}

// A solve that waits until opened (or the test ends), counting the solves it started.
class Gate {
 public:
  void open() {
    {
      std::lock_guard<std::mutex> l{m_};
      open_ = true;
    }
    cv_.notify_all();
  }
  void pass() {
    started_.fetch_add(1);
    std::unique_lock<std::mutex> l{m_};
    cv_.wait(l, [this] { return open_; });
  }
  int started() const { return started_.load(); }

 private:
  std::mutex m_;
  std::condition_variable cv_;
  bool open_ = false;
  std::atomic<int> started_{0};
};

// collect() until it is no longer pending (the main loop's polls), or 5 s.
can::RobustState collect_until_answered(node::ThreadedRobustPlanner& p, can::RobustAnswer& out) {
  const auto end = Clock::now() + std::chrono::seconds(5);
  can::RobustState s = can::RobustState::pending;
  while (Clock::now() < end && (s = p.collect(out)) == can::RobustState::pending)
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  return s;
}

TEST(RobustPlannerHost, TheAskBecomesTheRequestInSiUnits) {
  const can::RobustAsk a = ask_for(-2'500'000, 1'000'000);
  const robust::RobustRequest r = node::robust_request(a);
  EXPECT_DOUBLE_EQ(r.omega_rad_s, 41.27);
  EXPECT_DOUBLE_EQ(r.zeta, 0.79);
  EXPECT_NEAR(r.gain_m_per_duty, 0.066666667, 1e-12);
  EXPECT_DOUBLE_EQ(r.omega_pct, 10.0);
  EXPECT_DOUBLE_EQ(r.zeta_pct, 5.0);
  EXPECT_DOUBLE_EQ(r.duty_limit, Duty::from_centi_pct(5797).q16() / 65536.0);
  EXPECT_DOUBLE_EQ(r.tick_s, 100e-6);
  EXPECT_DOUBLE_EQ(r.start_m, 0.001);
  EXPECT_DOUBLE_EQ(r.target_m, -0.0025);
  EXPECT_EQ(r.max_stages, Profile::kCapacity);
}

// With the App's static curve (the ask's): the start and the target mapped onto the model's line
// through the curve's duties (plan_on_curve's map), so the plan's hold is the curve's; a target
// the curve cannot hold within the limit is not_holdable (the linear gain would hold it).
TEST(RobustPlannerHost, WithACurveTheRequestIsMappedThroughItsDuties) {
  const CurvePoint points[] = {{Duty::from_q16(-32'768), PositionNm{-10'000'000}},
                               {Duty::from_q16(0), PositionNm{0}},
                               {Duty::from_q16(32'768), PositionNm{16'000'000}}};
  const Curve curve = make_curve(points).value();
  can::RobustAsk a = ask_for(8'000'000, -5'000'000);
  a.curve = &curve;
  const robust::RobustRequest r = node::robust_request(a);
  // 8 mm on the upper segment (32 mm per full duty): 25 % hold; -5 mm on the lower (20): -25 %.
  EXPECT_NEAR(r.target_m / r.gain_m_per_duty, 0.25, 1e-12);
  EXPECT_NEAR(r.start_m / r.gain_m_per_duty, -0.25, 1e-12);
  std::printf("figure robust_request_curve_hold_error %.3g duty (limit 1e-12)\n",
              std::fabs(r.target_m / r.gain_m_per_duty - 0.25));
  const can::RobustAnswer ans = node::robust_answer(a, plan_of(r, {{0.5, 40}}));
  ASSERT_EQ(ans.reason, can::Reason::none);
  EXPECT_EQ(ans.profile[ans.profile.size() - 1].duty.q16(), 16'384) << "the curve's hold of 8 mm";
  // 30 mm needs 68.75 % by the curve (its upper segment extended), beyond the 57.97 % limit; by
  // the linear gain 45 %, holdable.
  a.target = PositionNm{30'000'000};
  robust::RobustPlan infeasible;
  infeasible.bad_input = true;
  infeasible.error = "no";
  EXPECT_EQ(node::robust_answer(a, infeasible).reason, can::Reason::not_holdable);
  a.curve = nullptr;
  EXPECT_EQ(node::robust_answer(a, infeasible).reason, can::Reason::infeasible);
}

// A plan: the stages in Q16 (rounded, within the limit), their ticks, the last holding; a refusal:
// infeasible for bad input, not_holdable for a target beyond the limit, plan_failed 256 for a
// solver failure or a plan the firmware cannot play.
TEST(RobustPlannerHost, ThePlanBecomesTheNodesAnswer) {
  const can::RobustAsk a = ask_for(3'000'000);
  const robust::RobustRequest rq = node::robust_request(a);
  can::RobustAnswer ans = node::robust_answer(a, plan_of(rq, {{0.5, 40}, {-0.7, 12}, {0.1, 3}}));
  ASSERT_EQ(ans.reason, can::Reason::none);
  ASSERT_EQ(ans.profile.size(), 4u);
  EXPECT_EQ(ans.profile[0].duty.q16(), 32768);
  EXPECT_EQ(ans.profile[0].length.count(), 40u);
  EXPECT_EQ(ans.profile[1].duty, -a.limit) << "a duty beyond the limit is clamped to it";
  EXPECT_EQ(ans.profile[1].length.count(), 12u);
  EXPECT_EQ(ans.profile[2].duty.q16(), 6554);
  EXPECT_EQ(ans.profile[3].duty.q16(), static_cast<std::int32_t>(std::lround(0.045 * 65536)));
  EXPECT_EQ(ans.profile[3].length.count(), 0u) << "the last stage holds";

  robust::RobustPlan bad;
  bad.bad_input = true;
  bad.error = "no profile of 18 stages within the duty limit settles every plant of the set";
  ans = node::robust_answer(a, bad);
  EXPECT_EQ(ans.reason, can::Reason::infeasible);
  EXPECT_EQ(ans.detail, 0);
  EXPECT_TRUE(ans.profile.empty());
  ans = node::robust_answer(ask_for(40'000'000), bad);
  EXPECT_EQ(ans.reason, can::Reason::not_holdable);
  EXPECT_EQ(ans.detail, 1);
  robust::RobustPlan failed;
  failed.error = "glp_simplex failed";
  ans = node::robust_answer(a, failed);
  EXPECT_EQ(ans.reason, can::Reason::plan_failed);
  EXPECT_EQ(ans.detail, can::kRobustPlannerFailed);
  std::vector<robust::StagedStage> many(Profile::kCapacity, {0.1, 2});
  ans = node::robust_answer(a, plan_of(rq, many));
  EXPECT_EQ(ans.reason, can::Reason::plan_failed) << "19 stages do not fit the firmware's profile";
  ans = node::robust_answer(a, plan_of(rq, {{std::nan(""), 2}}));
  EXPECT_EQ(ans.reason, can::Reason::plan_failed);
  ans = node::robust_answer(a, plan_of(rq, {{0.2, 0}}));
  EXPECT_EQ(ans.reason, can::Reason::plan_failed) << "a stage of 0 ticks before the hold";
}

TEST(RobustPlannerHost, TheAnswerComesFromTheWorkerAndIsHandedOverOnCollect) {
  Gate gate;
  std::atomic<std::thread::id> solver{};
  node::ThreadedRobustPlanner p{[&](const robust::RobustRequest& rq) {
    solver.store(std::this_thread::get_id());
    gate.pass();
    return plan_of(rq, {{0.5, 100}});
  }};
  can::RobustAnswer out;
  const auto asked = Clock::now();
  EXPECT_EQ(p.ask(ask_for(3'000'000), out), can::RobustState::pending);
  const double ask_ms = std::chrono::duration<double, std::milli>(Clock::now() - asked).count();
  std::this_thread::sleep_for(std::chrono::milliseconds(30));
  EXPECT_EQ(p.collect(out), can::RobustState::pending) << "an answer before the solve ended";
  gate.open();
  ASSERT_EQ(collect_until_answered(p, out), can::RobustState::planned);
  EXPECT_NE(solver.load(), std::this_thread::get_id()) << "solved on the caller's thread";
  ASSERT_EQ(out.profile.size(), 2u);
  EXPECT_EQ(out.profile[0].length.count(), 100u);
  EXPECT_EQ(p.solved(), 1u);
  EXPECT_EQ(p.dropped(), 0u);
  // (An ask() that waited for the solve would never return: the gate opens after it. The time is
  // for orientation; the limit is generous for a loaded machine under ThreadSanitizer.)
  std::printf("figure robust_planner_ask_call %.3f ms (limit 25)\n", ask_ms);
  EXPECT_LT(ask_ms, 25.0) << "ask() waited";
}

// A: being solved when B is asked; B: replaced by C before the worker started it; C: the answer.
// Then D cancelled while solved, and E: E's answer, never D's.
TEST(RobustPlannerHost, AReplacedOrCancelledAskIsNeverAnswered) {
  Gate gate;
  std::atomic<int> solves{0};
  node::ThreadedRobustPlanner p{[&](const robust::RobustRequest& rq) {
    solves.fetch_add(1);
    gate.pass();
    return plan_of(rq, {});
  }};
  can::RobustAnswer out;
  p.ask(ask_for(1'000'000), out);
  for (int i = 0; i < 500 && gate.started() == 0; ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  ASSERT_EQ(gate.started(), 1);
  p.ask(ask_for(2'000'000), out);
  p.ask(ask_for(3'000'000), out);
  gate.open();
  ASSERT_EQ(collect_until_answered(p, out), can::RobustState::planned);
  ASSERT_EQ(out.profile.size(), 1u);
  EXPECT_EQ(out.profile[0].duty.q16(), static_cast<std::int32_t>(std::lround(0.045 * 65536)))
      << "the answer is C's (3 mm)";
  EXPECT_EQ(solves.load(), 2) << "B was never started";
  EXPECT_EQ(p.dropped(), 2u);  // A's answer, and B
  // D, cancelled while (or before) it is solved; then E.
  p.ask(ask_for(4'000'000), out);
  p.cancel();
  p.ask(ask_for(-1'000'000), out);
  ASSERT_EQ(collect_until_answered(p, out), can::RobustState::planned);
  EXPECT_EQ(out.profile.hold_duty().q16(), static_cast<std::int32_t>(std::lround(-0.015 * 65536)));
  EXPECT_EQ(p.collect(out), can::RobustState::refused) << "an answer is handed over once";
  std::printf("figure robust_planner_dropped_answers %llu answers (limit 3)\n",
              static_cast<unsigned long long>(p.dropped()));
  EXPECT_EQ(p.dropped(), 3u);  // D: never started, or its answer (not collected, or after the cancel)
}

TEST(RobustPlannerHost, TheDestructorWaitsForTheSolveInProgress) {
  std::atomic<bool> finished{false};
  {
    node::ThreadedRobustPlanner p{[&](const robust::RobustRequest& rq) {
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
      finished.store(true);
      return plan_of(rq, {});
    }};
    can::RobustAnswer out;
    p.ask(ask_for(1'000'000), out);
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  EXPECT_TRUE(finished.load());
}

// ---- the node on real threads ----

// How long the stand-in solve takes (the real LP: tens of ms to about a second).
std::atomic<int> g_solve_ms{300};
// Its plan: the limit toward the target for 20 ms, then the hold (a paper-like dual stage).
robust::RobustPlan slow_solve(const robust::RobustRequest& rq) {
  std::this_thread::sleep_for(std::chrono::milliseconds(g_solve_ms.load()));
  const double toward = rq.target_m >= rq.start_m ? rq.duty_limit : -rq.duty_limit;
  const auto ticks = static_cast<std::uint32_t>(std::lround(0.004 / rq.tick_s));
  return plan_of(rq, {{toward, ticks}});
}
struct SlowPlanner : node::ThreadedRobustPlanner {
  SlowPlanner() : ThreadedRobustPlanner(slow_solve) {}
};
using RobustSimNode = can::Node<node::SimApp, can::NoParamStore, SlowPlanner>;

struct Rig {
  static constexpr std::uint32_t kTickUs = 200;
  ModelSpec spec{};
  std::unique_ptr<node::SimBoard> board;
  can::NoParamStore store;
  std::unique_ptr<RobustSimNode> node;
  hal::FakeCanPort port;
  std::unique_ptr<runtime::TickLoop> ticks;

  Rig() {
    EXPECT_EQ(sim::model_spec_for(host::default_plant(), kTickUs * 1e-6, spec), "");
    const auto model = make_model(spec);
    EXPECT_TRUE(model.ok());
    can::NodeParams params;
    params.omega_urad_s = static_cast<std::int32_t>(spec.omega_urad_s);
    params.zeta_ppm = static_cast<std::int32_t>(spec.zeta_ppm);
    params.gain_nm_per_duty = spec.gain_nm_per_duty;
    params.duty_limit_pct_x100 = 5797;
    params.tick_us = kTickUs;
    params.node_id = 1;
    const AppConfig config{Duty::from_centi_pct(5797), ticks_covering(kPlanDeadlineUs, kTickUs), Ticks{0}};
    auto plant = host::make_ideal_plant(host::default_plant());
    plant->reset(host::PlantState{});
    board = std::make_unique<node::SimBoard>(model.value(), config, std::move(plant));
    node = std::make_unique<RobustSimNode>(board->app, params, store);
    node::SimBoard& b = *board;
    ticks = std::make_unique<runtime::TickLoop>(
        kTickUs, [&b](std::int64_t) { return node::tick_sim_board(b, kTickUs * 1e-6); });
    ticks->go();
  }
  ~Rig() { stop(); }
  void stop() {
    if (ticks) ticks->stop();
    board->app.trip(Fault::external);
  }
  // One pass of the main loop (as runtime::run_node_loop: the App's, then the node's).
  void pass() {
    board->app.poll();
    node->poll(port);
  }
  // Passes (one per tick) until `done` or `limit`.
  template <class Done>
  bool run_until(Done done, std::chrono::milliseconds limit) {
    const auto end = Clock::now() + limit;
    while (Clock::now() < end) {
      pass();
      if (done()) return true;
      std::this_thread::sleep_for(std::chrono::microseconds(kTickUs));
    }
    return false;
  }
  bool done_at(std::int32_t um) {
    const Status s = board->app.status();
    return !node->robust_pending() && s.state == AppState::holding && s.move_done &&
           std::abs(s.target.nm() - um * 1000) <= 1000;
  }
  std::vector<can::Error> errors() {
    std::vector<can::Error> out;
    for (const CanFrame& f : port.sent)
      if (f.id == can::frame_id(1, can::Cmd::error)) out.push_back(can::decode<can::Error>(f).msg);
    return out;
  }
};

// While a 300 ms plan is computed (from the rest of a first move): the tick thread keeps time (the
// App's tick count follows the clock), every GetParam is answered in the pass that takes it, the
// heartbeat says not done; then the plan plays and the coil comes to rest on the target.
TEST(RobustPlannerNode, TheTicksAndTheMainLoopRunOnWhileThePlanIsComputed) {
  g_solve_ms.store(300);
  Rig r;
  // First to rest at 1 mm: its heartbeats say done until the robust Move comes.
  r.node->receive(can::encode(1, can::Move{1000, 0}));
  ASSERT_TRUE(r.run_until([&] { return r.done_at(1000); }, std::chrono::seconds(3)));
  r.run_until([] { return false; }, std::chrono::milliseconds(20));
  r.node->receive(can::encode(1, can::Move{3000, 5, 10, 0}));
  r.pass();
  ASSERT_TRUE(r.node->robust_pending());
  const std::uint32_t tick0 = r.board->app.status().tick;
  const auto t0 = Clock::now();
  int asked = 0, answered = 0, done_heartbeats = 0;
  double worst_answer_ms = 0;
  while (r.node->robust_pending() && Clock::now() - t0 < std::chrono::seconds(5)) {
    r.port.sent.clear();
    r.node->receive(can::encode(1, can::GetParam{static_cast<std::uint16_t>(can::Param::tick_us)}));
    CanFrame hb;
    hb.id = can::frame_id(1, can::Cmd::heartbeat);
    hb.remote = true;
    hb.len = 4;
    r.node->receive(hb);
    ++asked;
    const auto sent = Clock::now();
    r.pass();
    worst_answer_ms =
        std::max(worst_answer_ms, std::chrono::duration<double, std::milli>(Clock::now() - sent).count());
    for (const CanFrame& f : r.port.sent) {
      if (f.id == can::frame_id(1, can::Cmd::param_value)) ++answered;
      if (f.id == can::frame_id(1, can::Cmd::heartbeat) && can::decode<can::Heartbeat>(f).msg.move_done)
        ++done_heartbeats;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  const double planning_s = std::chrono::duration<double>(Clock::now() - t0).count();
  const std::uint32_t ticks_meanwhile = r.board->app.status().tick - tick0;
  const double ticks_expected = planning_s / (Rig::kTickUs * 1e-6);
  ASSERT_FALSE(r.node->robust_pending()) << "no answer within 5 s";
  const bool done = r.run_until([&] { return r.done_at(3000); }, std::chrono::seconds(3));
  // The ideal plant at rest: let it settle, then stop the ticks and read it.
  r.run_until([] { return false; }, std::chrono::milliseconds(500));
  const runtime::TickCounters& c = r.ticks->counters();
  r.stop();
  const double end_error_um = std::fabs(r.board->plant->state().x_m - 0.003) * 1e6;
  std::printf("figure robust_node_planning_time %.3f s (limit 0.3..5)\n", planning_s);
  std::printf("figure robust_node_ticks_while_planning %.3f of the clock's (limit >= 0.5)\n",
              ticks_meanwhile / ticks_expected);
  std::printf("figure robust_node_answers_while_planning %d of %d frames (limit all)\n", answered, asked);
  std::printf("figure robust_node_worst_pass_while_planning %.3f ms (limit 50)\n", worst_answer_ms);
  std::printf("figure robust_node_done_heartbeats_while_planning %d frames (limit 0)\n", done_heartbeats);
  std::printf("figure robust_node_end_error %.2f um (limit 5)\n", end_error_um);
  std::printf("  tick loop: %s\n", runtime::describe(r.ticks->latency(), c).c_str());
  EXPECT_GE(planning_s, 0.29);
  EXPECT_GE(ticks_meanwhile, 0.5 * ticks_expected) << "the tick thread stalled while the plan was computed";
  EXPECT_EQ(answered, asked);
  EXPECT_GE(asked, 20);
  EXPECT_LT(worst_answer_ms, 50.0) << "a main-loop pass waited for the plan";
  EXPECT_EQ(done_heartbeats, 0);
  EXPECT_TRUE(done) << "the plan never played to its hold";
  EXPECT_TRUE(r.errors().empty());
  EXPECT_LE(end_error_um, 5.0);
}

// A Move while the plan is computed wins: the plan's answer comes later and is dropped.
TEST(RobustPlannerNode, AMoveWhileThePlanIsComputedWinsAndItsAnswerIsDropped) {
  g_solve_ms.store(200);
  Rig r;
  r.run_until([] { return false; }, std::chrono::milliseconds(20));
  r.node->receive(can::encode(1, can::Move{3000, 5, 10, 0}));
  r.pass();
  ASSERT_TRUE(r.node->robust_pending());
  r.node->receive(can::encode(1, can::Move{-1000, 0}));
  r.pass();
  EXPECT_FALSE(r.node->robust_pending());
  EXPECT_TRUE(r.run_until([&] { return r.done_at(-1000); }, std::chrono::seconds(3)));
  // Past the end of the plan's solve (or it was cancelled before the worker took it): its answer
  // is dropped, nothing of it plays.
  r.run_until([] { return false; }, std::chrono::milliseconds(400));
  EXPECT_LE(r.node->robust_planner().solved(), 1u);
  EXPECT_EQ(r.node->robust_planner().dropped(), 1u);
  const Status s = r.board->app.status();
  EXPECT_EQ(s.target.nm(), -1'000'000);
  // (A plan that missed its start tick, or was predicted along a playback that changed, is made
  // again: those count too.)
  EXPECT_EQ(s.plans, 1u + s.late + s.outdated) << "the dropped plan was handed to the App";
  r.stop();
  EXPECT_NEAR(r.board->plant->state().x_m, -0.001, 5e-6);
  EXPECT_TRUE(r.errors().empty());
}

}  // namespace
