// The stages of the time-optimal generator (planner.hpp is the public entry): the planning
// frame, the first sign, the switch search, the trim solve and the end search, and the braking
// arc of the fallback, each a function of its own so it can be tested and budgeted on its own.
// Integer-only, bounded work, no heap.
//
// Derivation, and the names used for it
// -------------------------------------
// Plant, normalised: x' = w y, y' = -w (x - G u) - 2 zeta w y (x position, y = v / w, G the gain,
// u the duty); theta = w * tick. Under a duty held for a tick, s' = Phi (s - r) + r with r =
// (G u, 0) the duty's rest: Model::step. The goal is g = G h, h the Q16 hold duty (`hold_q16`).
//
// Frame (`Frame`, `make_frame`): positions relative to the goal, in units of 2^-shift nm. A
// constant duty never lengthens s - r (d/dt |s - r|^2 = -4 zeta w y^2), so no state of a plan
// leaves |s| <= |e0| + 2 |eq1| + 2 |eq2|; `shift` scales that bound to 2^30, which keeps every step
// in Model::step's range and gives small gains the resolution they need (at 1 um per full duty a
// Q16 step of hold duty moves the goal by 0.015 nm). Duties do not depend on the scale. `e0` is
// the start, `dev_plus` / `dev_minus` the rests of +L and -L (L = `limit_q16`).
//
// Arcs (`Arcs`): for a first sign s everything is multiplied by s, so arc 1 always drives +
// toward `eq1` = s G (s L - h) and arc 2 - toward `eq2` = s G (-s L - h); `f0` = s e0. A free
// tick's duty is h + s w / 2^16 with w its frame deviation duty (Q16), within [`w2`, `w1`] =
// [-L - s h, L - s h].
//
// First sign (`first_sign`): brake now (arc 2 of s = +1) and see where the coil stops, between
// ticks (`stop_x_fine`); short of the goal: drive forward first.
//
// Switch search (`switch_search`): keep driving arc 1 while braking from there would still stop
// short of the goal (`KeepDriving`); `n1` is the last such tick, found by bisection below the
// peak of arc 1. Braking from the states at n1 and n1 + 1 brackets the end: [`end_lo`, `end_hi`].
// The continuous end `end_est` interpolates between the two braking arcs by where the goal falls
// between their stop points: braking is nearly a rotation about eq2, so a stop point s gives the
// speed at the reversal, v = sqrt((s - eq2)^2 - d^2) (d = x - eq2), which the reversal's fraction
// f of its tick changes linearly; f and the braking time tau follow linearly from v
// (`bracket_share`), refined by a few braking searches when the bracket is wide.
// Two cases have no switch after the turn of a backward start (or the first tick from rest):
// braking from there already overshoots. If the coil then lies behind eq2, that braking is a
// swing through eq2 past the goal, and every later state of arc 1 swings farther (KeepDriving is
// monotone along arc 1): no one-reversal move in this frame (`beyond`), nor in the other sign's,
// which drives away first. Otherwise the reversal lies within the tick of the turn
// (`turn_tick`), which is then the bracket.
//
// Trim solve (`trim_solve`): the reversal tick j (a cell: n1 - 1, n1 or n1 + 1) and the last two
// ticks before the end n carry free duties wa, wc, wb (wc only when j + 3 <= n). The end state is
// affine in them: z(n) = `z0` + (wa ma + wc mc + wb mb) 2^E, where z0 is the end with the free
// ticks at the goal's duty, gamma = (I - Phi)(G, 0) the response to one tick of full deviation,
// mb = gamma, mc = Phi gamma and ma = Phi^(n - 1 - j) gamma (int32 vectors near 2^28, `Gamma`;
// 2^E = 2^(exp - 46 + shift) their scale). z(n) = 0 is two equations; by Cramer's rule with
// det = ma x mb (u x v = u.x v.y - u.y v.x):
//   wa = wa0 + wc da,  wa0 = -(z0 x mb) 2^-E / det,  da = -(mc x mb) / det,
//   wb = wb0 + wc db,  wb0 = -(ma x z0) 2^-E / det,  db = -(ma x mc) / det,
// a line in wc (carried with 32 fractional bits, "L32"), narrowed to where all three duties lie
// within the limit (`line_range`). The duties are played in Q16, so each carries a rounding
// error of up to 1/2 LSB that moves the end by up to |gamma| 2^-17 (a fraction theta of G / 2^17:
// large for fast plants on long ticks). Along the line, wc is therefore the Q16 value whose
// rounded wa, wb leave the smallest residual |ea ma + eb mb| (ea, eb their rounding errors;
// `pick_on_line`, up to kLineCandidates values around the middle). When the line leaves the
// limit but one direction of drive is within kNearDuty of the hold, a near miss is taken: one
// free tick alone removing what it can of z0 (its least-squares duty), if the end it leaves is
// within gain / 2^kNearBits.
//
// End search (`end_search`): the first end n at which some cell admits trims within the limit
// (the time-optimal one on the tick grid): end_est, then later ends by a gallop and bisection,
// then earlier ones from end_lo; then, when the rounding residual is poor, up to kExtraEnds later
// ends for a better one. Bounded: at most 3 x (2 + 2 x 16 + 8 + 2 x 16) + 2 x kExtraEnds trim
// solves. When nothing fits (the grid's braking test misjudged the sign at a knife edge), the
// search is retried with the other first sign; not when the reversal was pinned to the turn's
// tick (there neither near misses nor the other sign reach the goal: the coil is past the edge of
// the one-reversal region).
//
// Braking (`brake_arc`), the fallback when no one-reversal move exists: full drive against the
// motion, with rest r, until the velocity turns. For any point c = (c, 0) between the rests of
// full drive (the goal, or 0), d/dt |s - c|^2 = 2 w y (r - c) - 4 zeta w y^2 <= 0 while the
// velocity keeps its sign (r - c has the sign of -y): the coil turns no farther from c than it
// started. Undamped, each turn beyond a rest comes back past it by as much, so every arc takes
// about two reaches off the amplitude; plan_optimal then plans the one-reversal move from the
// turn, in the same frame (its bound still holds: |s| did not grow).
#pragma once

#include <cstdint>

#include "ldm/expected.hpp"
#include "ldm/fixed.hpp"
#include "ldm/model.hpp"
#include "ldm/profile.hpp"
#include "ldm/units.hpp"

namespace ldm {

enum class PlanError : std::uint8_t {
  duty_limit_invalid,   // limit not in (0, 100 %]
  target_not_holdable,  // |hold duty| must be strictly below the limit
  state_out_of_range,   // |x|, |v / w| must be below 2^30 nm
  move_too_long,        // an arc would exceed Model::kMaxArcTicks ticks
  no_trim_solution,     // no one-reversal move from this start (see planner.hpp)
};

// The optimal profile and how it was built (for tests, tools and status).
struct OptimalPlan {
  Profile profile;
  std::int8_t first_sign = 1;     // +1: the first arc drives at +limit
  std::uint32_t switch_tick = 0;  // index of the tick carrying the reversal (trim duty 1)
  std::uint32_t end_tick = 0;     // ticks until the hold starts (the last carries trim duty 2)
  Duty trim1{};                   // duty of the reversal tick
  Duty trim2{};                   // duty of the last tick before the hold
  Duty hold{};
  std::int32_t goal_nm = 0;  // rest position of the hold duty (the target, rounded)
  // Effective continuous instants in ticks * 2^16: the reversal and the start of the hold,
  // from the trim duties read as the fraction of their tick spent at each neighbouring level.
  std::int64_t switch_q16 = 0;
  std::int64_t end_q16 = 0;
};

namespace planner {

// The stages, for a probe that watches them (the QEMU budget image counts instructions per
// stage this way; NoProbe costs nothing).
enum class PlanStage : std::uint8_t {
  frame,
  first_sign,
  switch_search,
  end_search,
  trim_solve,
  profile,
  braking
};
struct NoProbe {
  constexpr void enter(PlanStage) {}
  constexpr void leave(PlanStage) {}
};

// ---------------------------------------------------------------------------------------------
// Searches on the tick grid.

// One step, out of line, for the call sites off the hot loops: Model::step is inlined for the
// tick interrupt, and every inlined copy costs about 70 bytes of flash.
[[gnu::noinline]] constexpr State step_once(const Model& m, State s, std::int32_t eq, unsigned k) {
  return m.step(s, eq, k);
}

// Last offset n (counted from s, which must satisfy pred) for which pred holds under the duty
// whose rest is eq, assuming pred holds on [0, n*] and fails on (n*, 2 n* + 1]: exponential
// search then successive approximation, at most 2 * kPowers steps.
struct Reach {
  std::uint32_t ticks;
  State state;
  bool saturated;
};

template <class Pred>
constexpr Reach last_true(const Model& m, State s, std::int32_t eq, Pred pred, unsigned first_k = 0) {
  // A caller that knows the answer is at least 2^first_k starts there (one step, not
  // first_k + 1); if the guess overshoots, the search starts from the first tick. Then steps of
  // 2^k, 2^(k+1), ... while pred holds, and down again, 2^(k-1) ... 1: one loop, so that the hot
  // step is inlined once.
  unsigned k = first_k;
  std::uint32_t n = 0;
  bool growing = true;
  for (;;) {
    if (growing && k >= Model::kPowers) return Reach{n, s, true};
    const State cand = m.step(s, eq, k);
    if (pred(cand)) {
      s = cand;
      n += std::uint32_t{1} << k;
      if (!growing) {
        if (k == 0) break;
        --k;
      } else if (n != std::uint32_t{1} << k) {
        ++k;  // from offset 2^k on, each step doubles the offset
      }
    } else if (growing && n == 0 && k != 0) {
      k = 0;  // the guess overshot: from the first tick
    } else {
      growing = false;
      if (k == 0) break;
      --k;
    }
  }
  return Reach{n, s, false};
}

// Braking from a forward-moving state (y > 0) under the duty resting at eq: the last tick
// before its velocity reaches zero, and the state there (s itself, 0 ticks, when it is not
// moving forward). The same search finds the peak of an arc (eq its rest) and, mirrored, the
// turn of a backward start. `hint` carries 2^hint <= half the previous answer between calls on
// nearby states: a start that is safe, since the velocity's first zero comes within half a
// damped period and stays negative for the next half period, so a positive velocity at 2^hint
// means the zero is later.
struct Braking {
  std::uint32_t ticks = 0;
  State last{};
  bool saturated = false;
};

constexpr Braking brake(const Model& m, State s, std::int32_t eq, unsigned& hint) {
  if (s.y_nm <= 0) return Braking{0, s, false};
  const Reach r = last_true(
      m, s, eq, [](State c) { return c.y_nm > 0; }, hint);
  hint = r.ticks >= 4 ? fx::bit_length(r.ticks) - 2 : 0;
  return Braking{r.ticks, r.state, r.saturated};
}

constexpr State negate(State s) { return State{-s.x_nm, -s.y_nm}; }

// ---------------------------------------------------------------------------------------------
// Stage 0: the planning frame.

// v * 2^up, rounded to nearest when up < 0 (the caller keeps v * 2^up within int64).
[[gnu::noinline]] constexpr std::int64_t scale_pow2(std::int64_t v, int up) {
  if (up >= 0)
    return static_cast<std::int64_t>(fx::shl64(static_cast<std::uint64_t>(v), static_cast<unsigned>(up)));
  // As fx::shift_round: the magnitude rounded half away from zero, (|v| / 2^(n - 1) + 1) / 2.
  const std::uint64_t q = (fx::shr64(fx::magnitude(v), static_cast<unsigned>(-up - 1)) + 1) >> 1;
  return v < 0 ? -static_cast<std::int64_t>(q) : static_cast<std::int64_t>(q);
}

struct Frame {
  int shift = 0;               // frame unit = 2^-shift nm
  State e0{};                  // start - goal
  std::int32_t dev_plus = 0;   // rest of +limit - goal (>= 0)
  std::int32_t dev_minus = 0;  // rest of -limit - goal (<= 0)
  std::int64_t hold_q16 = 0;
  std::int64_t limit_q16 = 0;
};

// The frame bound: every state a plan visits satisfies |s| <= |e0| + 2 |eq1| + 2 |eq2| (a
// constant duty never lengthens s - rest, see Model::step), so |s - rest| <= |e0.x| + |e0.y| +
// 3 (dev_plus - dev_minus) =: B. Scaling B to at most 2^30 keeps every step in range
// (|rest| + |s - rest| <= 2^30 + 2^30 / 3 < Model::kStepReach).
constexpr unsigned kFrameBits = 30;

// `start` in range (|x|, |y| < 2^30), |hold| < limit <= 2^16.
constexpr Frame make_frame(const Model& m, State start, std::int64_t hold_q16, Duty limit) {
  const std::int64_t gain = m.spec().gain_nm_per_duty;
  const std::int64_t lim = limit.q16();
  // Everything first in nm * 2^-16 (exact): below 2^47.
  const std::int64_t goal_q16 = gain * hold_q16;
  const std::int64_t ex = (std::int64_t{start.x_nm} << 16) - goal_q16;
  const std::int64_t ey = std::int64_t{start.y_nm} << 16;
  const std::int64_t plus = gain * (lim - hold_q16);
  const std::int64_t minus = gain * (-lim - hold_q16);
  const std::int64_t bound = fx::abs64(ex) + fx::abs64(ey) + 3 * (plus - minus);  // < 2^49
  Frame f;
  f.shift =
      static_cast<int>(kFrameBits) + 16 - static_cast<int>(fx::bit_length(static_cast<std::uint64_t>(bound)));
  const int up = f.shift - 16;  // from nm * 2^-16 to the frame
  const auto to_frame = [up](std::int64_t v) { return static_cast<std::int32_t>(scale_pow2(v, up)); };
  f.e0 = State{to_frame(ex), to_frame(ey)};
  f.dev_plus = to_frame(plus);
  f.dev_minus = to_frame(minus);
  f.hold_q16 = hold_q16;
  f.limit_q16 = lim;
  return f;
}

// num / den * 2^16 (truncated), with about 15 significant bits of the larger of the two (a num
// far below den keeps fewer of its own): one 32-bit division once both are scaled to keep 16 bits
// of the larger. Saturates at 2^31 - 1 (and for den == 0). 32-bit arguments: every caller's are
// (speeds and trim duties).
constexpr std::uint32_t ratio_q16(std::uint32_t num, std::uint32_t den) {
  // Keep 16 bits of the larger, so that num << 16 fits 32 bits (fractions keep all of den's).
  const std::uint32_t big = num > den ? num : den;
  const unsigned bb = fx::bit_length(big);
  const unsigned drop = bb > 16 ? bb - 16 : 0;
  num >>= drop;
  den >>= drop;
  if (den == 0) return 0x7FFF'FFFFu;
  const std::uint32_t q = (num << 16) / den;
  return q > 0x7FFF'FFFFu ? 0x7FFF'FFFFu : q;
}

// A start this close to the goal (L1, frame units: gain / 2^22 nm) is at rest on it already.
constexpr std::int64_t gain_times_pow2(const Model& m, int sh) {  // gain * 2^sh, saturating
  const std::int64_t gain = m.spec().gain_nm_per_duty;
  const auto g = static_cast<std::uint64_t>(gain);
  return static_cast<std::int64_t>(sh >= 0 ? (sh >= 33 ? INT64_MAX : fx::shl64(g, static_cast<unsigned>(sh)))
                                           : (sh <= -63 ? 0 : fx::shr64(g, static_cast<unsigned>(-sh))));
}
constexpr std::int64_t at_goal_tolerance(const Model& m, int shift) { return gain_times_pow2(m, shift - 22); }

// ---------------------------------------------------------------------------------------------
// Stage 1: the first sign.

// Where a braked state stops, between the ticks: from the last tick with y > 0 (x_k, y_k) and
// the next (y_k1 <= 0), the velocity falls linearly to zero at g = y_k / (y_k - y_k1) of the
// tick, so x_stop = x_k + theta y_k g / 2 (dx/dt = theta y per tick; theta ~ the one-tick
// matrix's a12). The tick grid alone reads a stop within the first tick as the start itself
// (the first sign then comes out wrong for tiny moves from moving states) and misses the top of
// a fast arc by up to R theta^2 / 8 (the switch then lands a tick late). The same fraction g
// gives how long braking lasts, in ticks * 2^16 (saturating at 2^32 - 1): the ticks with a
// positive velocity plus the fraction of the next one before the velocity's zero.
struct Stop {
  std::int64_t x = 0;
  std::uint32_t tau_q16 = 0;
};
constexpr Stop fine_stop(const Model& m, const Braking& b, std::int32_t eq) {
  const std::uint32_t whole = b.ticks >= 0xFFFFu ? 0xFFFF'0000u : b.ticks << 16;
  if (b.last.y_nm <= 0) return Stop{b.last.x_nm, whole};
  const State next = step_once(m, b.last, eq, 0);  // y <= 0
  const auto yk = static_cast<std::uint32_t>(b.last.y_nm);
  const std::uint32_t g =
      ratio_q16(yk, yk + static_cast<std::uint32_t>(fx::magnitude(next.y_nm)));                  // <= 2^16
  const std::uint64_t move = (static_cast<std::uint64_t>(m.power(0).a12) * yk) >> Model::kFrac;  // theta y_k
  return Stop{std::int64_t{b.last.x_nm} + static_cast<std::int64_t>((move * g) >> 17),
              whole + (g > 0xFFFFu ? 0xFFFFu : g)};
}
constexpr std::int64_t stop_x_fine(const Model& m, State s, std::int32_t eq) {
  unsigned hint = 0;
  return fine_stop(m, brake(m, s, eq, hint), eq).x;
}

// +1 when the move drives toward + first. Moving forward (or at rest): brake now and see where
// it stops; short of the goal -> drive forward first. Mirror for backward motion.
constexpr int first_sign(const Model& m, const Frame& f) {
  if (f.e0.y_nm >= 0) return stop_x_fine(m, f.e0, f.dev_minus) < 0 ? 1 : -1;
  return -stop_x_fine(m, negate(f.e0), -f.dev_plus) > 0 ? -1 : 1;
}

// The two arcs in the frame of one first sign: arc 1 drives + toward eq1, arc 2 - toward eq2.
struct Arcs {
  int sign = 1;
  State f0{};
  std::int32_t eq1 = 0, eq2 = 0;
  std::int64_t w1 = 0, w2 = 0;  // frame deviation duties of the arcs, Q16 (the trims' bounds)
};

constexpr Arcs arcs_for(const Frame& f, int sign) {
  Arcs a;
  a.sign = sign;
  a.f0 = sign > 0 ? f.e0 : negate(f.e0);
  a.eq1 = sign > 0 ? f.dev_plus : -f.dev_minus;
  a.eq2 = sign > 0 ? f.dev_minus : -f.dev_plus;
  a.w1 = f.limit_q16 - sign * f.hold_q16;
  a.w2 = -f.limit_q16 - sign * f.hold_q16;
  return a;
}

// ---------------------------------------------------------------------------------------------
// Stage 2: the switch search.

// "Braking from c would still stop short of the goal" (frame: the goal at 0, eq2 < 0). Two
// cheap answers first: a state at or past the goal does not stop short; and one within
// |eq2| of eq2 does (a constant duty never lengthens c - eq2, so the stop lies at most
// |c - eq2| beyond eq2; the margin covers the grid's rounding). Otherwise the braking search.
struct KeepDriving {
  const Model* m;
  std::int32_t eq2;
  std::uint64_t short_r2;  // (|eq2| - margin)^2, or 0
  unsigned hint = 0;

  constexpr KeepDriving(const Model& model, std::int32_t eq) : m{&model}, eq2{eq}, short_r2{0} {
    const std::int64_t r = -std::int64_t{eq} - (-std::int64_t{eq} >> 16) - 256;
    if (r > 0) short_r2 = static_cast<std::uint64_t>(r * r);
  }
  constexpr bool operator()(State c) {
    if (c.y_nm < 0 || c.x_nm >= 0) return false;
    const std::int64_t dx = std::int64_t{c.x_nm} - eq2;
    const std::int64_t dy = c.y_nm;
    if (static_cast<std::uint64_t>(dx * dx) + static_cast<std::uint64_t>(dy * dy) < short_r2) return true;
    const Braking b = brake(*m, c, eq2, hint);
    // The stop lies between the grid's x_k and x_k + theta y_k / 2: only in between is the next
    // tick needed to place it.
    if (b.last.x_nm >= 0) return false;
    if (b.last.y_nm <= 0) return true;
    const std::uint64_t half_move =
        (static_cast<std::uint64_t>(m->power(0).a12) * static_cast<std::uint64_t>(b.last.y_nm)) >>
        (Model::kFrac + 1);
    if (std::int64_t{b.last.x_nm} + static_cast<std::int64_t>(half_move) < 0) return true;
    return fine_stop(*m, b, eq2).x < 0;
  }
};

// Braking searches that narrow the end estimate in a wide bracket.
constexpr int kEndIterations = 3;

struct Switch {
  bool ok = false;
  std::uint32_t n1 = 0;      // last tick of full arc 1 on the grid (the reversal's tick)
  std::uint32_t end_lo = 0;  // the end tick lies in [end_lo, end_hi] (almost always)
  std::uint32_t end_hi = 0;
  std::uint32_t end_est = 0;  // the estimated time-optimal end tick
  // No one-reversal move in this frame (nor in the other sign's): the coil, at rest or just
  // turned by arc 1, lies behind eq2 and braking from its first moving state overshoots the goal.
  bool beyond = false;
  // The reversal must lie within the tick of the turn (braking right after it overshoots).
  bool turn_tick = false;
};

// One side of the end estimate's bracket: a reversal at fraction f (Q16) of its tick, the
// braking that follows (tau, ticks * 2^16 from the reversal), where it stops (s, frame) and the
// speed that stop implies (v, frame; see speed_of).
struct EndBracket {
  std::uint32_t f_q16 = 0;
  std::uint32_t tau_q16 = 0;
  std::int32_t s = 0;
  std::uint32_t v = 0;
};

// Braking is (nearly) a rotation about eq2: from distance d = x - eq2 at speed v it stops at
// eq2 + sqrt(d^2 + v^2). So a stop point gives the speed, v = sqrt((s - eq2)^2 - d^2), which is
// what the reversal's fraction changes linearly; the goal (s = 0) needs v* = sqrt(eq2^2 - d^2).
// Both the drive-dominated case (s quadratic in v) and the spring-dominated one (s linear in v)
// come out right.
constexpr std::uint32_t speed_of(std::int64_t s, std::int32_t eq2, std::int64_t d) {
  const std::int64_t r = s - eq2;
  if (r <= d) return 0;
  return fx::isqrt(static_cast<std::uint64_t>(r * r) - static_cast<std::uint64_t>(d * d));
}

// Between lo and hi (hi.tau >= lo.tau): the fraction g of the way, in Q16, from lo.v to hi.v.
constexpr std::uint32_t bracket_share(const EndBracket& lo, const EndBracket& hi, std::uint32_t v_goal) {
  if (hi.v <= lo.v) return 0;
  const std::uint32_t g = ratio_q16(v_goal > lo.v ? v_goal - lo.v : 0, hi.v - lo.v);
  return g > 65536u ? 65536u : g;
}
constexpr std::uint32_t lerp_q16(std::uint32_t a, std::uint32_t b, std::uint32_t g) {
  return a + static_cast<std::uint32_t>((std::uint64_t{b - a} * g) >> 16);  // b >= a
}

constexpr Switch switch_search(const Model& m, const Arcs& a) {
  Switch out;
  // If moving backward in the frame, arc 1 first turns it around.
  State s_a = a.f0;
  State before_turn = a.f0;
  std::uint32_t n_a = 0;
  if (a.f0.y_nm < 0) {
    // The last backward tick: braking's search on the mirrored state (the dynamics are odd, up
    // to the rounding of ties, which the step below settles), the state itself by the model.
    unsigned no_hint = 0;
    const Braking turn = brake(m, negate(a.f0), -a.eq1, no_hint);
    if (turn.saturated) return out;
    before_turn = m.advance(a.f0, a.eq1, turn.ticks);
    s_a = step_once(m, before_turn, a.eq1, 0);
    n_a = turn.ticks + 1;
    // At the turn the velocity is near 0, and the single step may round it to just below
    // what the search's sum of steps saw; one more tick of arc 1 settles it.
    if (s_a.y_nm < 0) {
      before_turn = s_a;
      s_a = step_once(m, s_a, a.eq1, 0);
      ++n_a;
    }
  }
  // Keep driving while braking from here would still stop short of the goal. The switch comes
  // before the peak of arc 1, and for the half period after the peak the state moves backward
  // (the predicate is false), so a bisection over bit_length(peak + 1) bits finds the last tick.
  KeepDriving keep{m, a.eq2};
  std::uint32_t n1 = n_a;
  State p = s_a;
  if (keep(s_a)) {
    // From rest the first tick of arc 1 sets it moving: the peak is counted from there.
    unsigned no_hint = 0;
    const bool at_rest = s_a.y_nm <= 0;
    const State moving = at_rest ? step_once(m, s_a, a.eq1, 0) : s_a;
    // At rest behind eq2 (keep() holds at rest whatever the distance): when braking from the
    // first moving state already swings past the goal, nothing later on arc 1 stops short.
    if (at_rest && moving.x_nm < a.eq2 && !keep(moving)) {
      out.beyond = true;
      return out;
    }
    const Braking peak = brake(m, moving, a.eq1, no_hint);
    const std::uint64_t peak_ticks = std::uint64_t{peak.ticks} + (at_rest ? 1 : 0);
    const unsigned bits = peak.saturated ? Model::kPowers : fx::bit_length(peak_ticks + 1);
    std::uint32_t n = 0;
    for (unsigned j = bits; j-- > 0;) {
      const State cand = step_once(m, p, a.eq1, j);  // each step is followed by a braking search
      if (keep(cand)) {
        p = cand;
        n += std::uint32_t{1} << j;
      }
    }
    n1 += n;
  } else if (n_a > 0) {
    // Braking right after the turn already overshoots. With the coil behind eq2 that braking is
    // a swing through eq2 past the goal, and every later state of arc 1 swings farther (keep()
    // is monotone along it): no one-reversal move. Otherwise the reversal lies within the tick
    // of the turn itself, so the bracket is that tick.
    if (s_a.x_nm < a.eq2) {
      out.beyond = true;
      return out;
    }
    out.turn_tick = true;
    n1 = n_a - 1;
    p = before_turn;
  }
  // Braking from the last state before the switch and from the first one past it: the end
  // lies between, and their stop points place the reversal within its tick.
  const State p1 = step_once(m, p, a.eq1, 0);
  unsigned hint = keep.hint;
  const Braking b0 = brake(m, p, a.eq2, hint);
  const Braking b1 = brake(m, p1, a.eq2, hint);
  if (b0.saturated || b1.saturated) return out;
  // Each arc must stay within the powers (the trim's margins included).
  if (n1 + 2 > Model::kMaxArcTicks || b1.ticks + 8 > Model::kMaxArcTicks) return out;
  out.ok = true;
  out.n1 = n1;
  // Braking time usually grows with the speed at the reversal, but not always (an overdamped
  // coil moving fast may stop sooner than one creeping), so the bracket takes both orders.
  const std::uint32_t e0 = n1 + b0.ticks, e1 = n1 + 1 + b1.ticks;
  const std::uint32_t e_min = e0 < e1 ? e0 : e1;
  out.end_lo = e_min > 2 ? e_min : 2;
  out.end_hi = (e0 > e1 ? e0 : e1) + 3;
  // The continuous end: a reversal at fraction f of tick n1 is followed by braking for tau(f)
  // ticks; the goal lies between f = 0 (braking from p) and f = 1 (from p1). Interpolated by
  // the stop points when the window is narrow; in a wide one (one direction of drive much
  // weaker than the other) by the speeds they imply, narrowed by a few braking searches at the
  // interpolated fraction. Stops stay within int32 (the frame's bound).
  const Stop s0 = fine_stop(m, b0, a.eq2), s1 = fine_stop(m, b1, a.eq2);
  EndBracket lo{0, s0.tau_q16, static_cast<std::int32_t>(s0.x), 0};
  EndBracket hi{65536, s1.tau_q16, static_cast<std::int32_t>(s1.x), 0};
  std::uint64_t t = (std::uint64_t{n1} << 16) + lo.tau_q16;
  const std::int64_t d = std::int64_t{p.x_nm} - a.eq2;
  if (lo.s < 0 && hi.s >= 0) {
    // hi's tau counts from tick n1 + 1: from n1, like lo's.
    hi.tau_q16 = hi.tau_q16 > 0xFFFE'FFFFu ? 0xFFFF'FFFFu : hi.tau_q16 + 65536u;
    const bool wide = hi.tau_q16 > lo.tau_q16 + (std::uint32_t{5} << 16) && d > 0;
    std::uint32_t v_goal;
    if (wide) {
      v_goal = speed_of(0, a.eq2, d);
      lo.v = speed_of(lo.s, a.eq2, d);
      hi.v = speed_of(hi.s, a.eq2, d);
    } else {
      // Linear in s: the same formula with v = s (shifted to be non-negative).
      v_goal = static_cast<std::uint32_t>(-std::int64_t{lo.s});
      hi.v = static_cast<std::uint32_t>(std::int64_t{hi.s} - lo.s);
    }
    for (int it = 0; hi.tau_q16 >= lo.tau_q16; ++it) {
      const std::uint32_t g = bracket_share(lo, hi, v_goal);
      const std::uint32_t f = lerp_q16(lo.f_q16, hi.f_q16, g);
      t = (std::uint64_t{n1} << 16) + lerp_q16(lo.tau_q16, hi.tau_q16, g);  // tau counted from n1
      if (!wide || it == kEndIterations || hi.f_q16 - lo.f_q16 <= 1) break;
      // Braking after a reversal tick at fraction f: its rest lies f of the way from eq2 to eq1.
      const auto eq_f = static_cast<std::int32_t>(a.eq2 + ((std::int64_t{a.eq1} - a.eq2) * f >> 16));
      const Braking b = brake(m, step_once(m, p, eq_f, 0), a.eq2, hint);
      if (b.saturated) break;
      const Stop sb = fine_stop(m, b, a.eq2);
      const std::uint32_t tau = sb.tau_q16;
      const auto stop = static_cast<std::int32_t>(sb.x);
      const EndBracket at{f, tau > 0xFFFE'FFFFu ? 0xFFFF'FFFFu : tau + 65536u, stop,
                          speed_of(stop, a.eq2, d)};
      (at.s < 0 ? lo : hi) = at;
    }
    // A bracket whose braking shortens with speed: take the end of the side stopping nearer.
    if (hi.tau_q16 < lo.tau_q16)
      t = (std::uint64_t{n1} << 16) + (-std::int64_t{lo.s} < hi.s ? lo.tau_q16 : hi.tau_q16);
  }
  const std::uint64_t est = (t + 0xFFFFu) >> 16;  // ceil
  const std::uint64_t est_lo = out.end_lo > n1 + 2 ? out.end_lo : n1 + 2;
  out.end_est = static_cast<std::uint32_t>(est < est_lo ? est_lo : est > out.end_hi ? out.end_hi : est);
  return out;
}

// ---------------------------------------------------------------------------------------------
// Stage 3: the trim solve.

// gamma = (I - Phi)(G, 0) from the one-tick matrix, exactly (nm * 2^-30 per full duty), then
// scaled to about 2^28 for the int32 steps: gamma = v * 2^(exp - 30) nm per full duty. The model
// builds it (Model::trim_response).
struct Gamma {
  State v{};
  int exp = 0;
};

constexpr Gamma make_gamma(const Model& m) { return Gamma{m.trim_response(), m.trim_response_exp()}; }

constexpr std::int64_t cross(State u, State v) {
  return std::int64_t{u.x_nm} * v.y_nm - std::int64_t{u.y_nm} * v.x_nm;
}

// The rounding residual pick_on_line is content with: gain / 2^kResidualBits nm, in its units
// (see Trim::residual: nm * 2^(47 - Gamma::exp)).
constexpr int kResidualBits = 21;
constexpr std::int64_t good_enough(const Model& m, const Gamma& g) {
  return gain_times_pow2(m, 47 - kResidualBits - g.exp);
}

// A near miss may leave the end up to gain / 2^kNearBits nm off the goal: in frame units. Near
// misses are only looked for when one direction of drive is within kNearDuty (Q16) of the hold,
// the only case where exact trims run out (0 for none).
constexpr int kNearBits = 21;
constexpr std::int64_t kNearDuty = 128;
constexpr std::int64_t near_tolerance(const Model& m, const Arcs& a, int shift) {
  if (a.w1 > kNearDuty && -a.w2 > kNearDuty) return 0;
  const std::int64_t tol = gain_times_pow2(m, shift - kNearBits);
  return tol > 0 ? tol : 1;
}

// Up to this many Q16 values of the middle free duty are tried along the line of exact
// solutions for the one whose rounded duties leave the smallest end error.
constexpr int kLineCandidates = 16;

// The trim of one (reversal tick j, end n): frame deviation duties in Q16, or why it failed.
struct Trim {
  // 0: found; +1: the reversal trim needs more drive than the limit (the reversal belongs a
  // tick later); -1: less (a tick earlier); 2: no solution for another reason.
  int status = 2;
  bool three = false;  // the second-last tick is free too
  std::int32_t wa = 0, wc = 0, wb = 0;
  // The end error the Q16 rounding of wa, wb leaves, |ea ma + eb mb| (L1; e the rounding
  // errors in 2^-16 LSB, m in Gamma units * 2^-15): nm * 2^(47 - Gamma::exp).
  std::int64_t residual = 0;
};

// The end-state data of one (j, n), independent of the trims.
struct TrimSystem {
  bool three = false;
  std::uint32_t mid_reverse = 0;  // full arc-2 ticks between the reversal and the free tail
  State z0{};                     // end with the free ticks at the goal's duty (frame)
  State ma{}, mb{}, mc{};         // responses (Gamma units)
};

constexpr TrimSystem trim_system(const Model& m, const Arcs& a, const Gamma& g, const State& after_reversal,
                                 std::uint32_t j, std::uint32_t n) {
  TrimSystem t;
  t.three = j + 3 <= n;
  t.mid_reverse = n - j - (t.three ? 3 : 2);
  State z = m.advance(after_reversal, a.eq2, t.mid_reverse);
  if (t.three) z = step_once(m, z, 0, 0);
  t.z0 = step_once(m, z, 0, 0);
  t.mb = g.v;
  t.mc = step_once(m, g.v, 0, 0);
  t.ma = m.advance(g.v, 0, n - 1 - j);
  return t;
}

// Free duties on the line are carried in L32 units: Q16 LSB * 2^32 (32 fractional bits).
constexpr int kLineFrac = 32;
constexpr std::int64_t kLineHalf = std::int64_t{1} << (kLineFrac - 1);

// out = num * 2^sh / det; false when |out| would reach 2^(18 + kLineFrac) (beyond any trim) or
// det is too small to trust.
constexpr bool solve_cramer(std::int64_t num, const fx::Reciprocal& inv_det, unsigned det_bits, int sh,
                            std::int64_t& out) {
  const unsigned bn = fx::bit_length(fx::magnitude(num));
  if (det_bits < 16) return false;
  if (static_cast<int>(bn) + sh > static_cast<int>(det_bits) + 18 + kLineFrac) return false;
  out = inv_det.div(num, sh);
  return true;
}

// num * 2^up / den, within |num * 2^up / den| * 2^-14 + 1: 16 significant bits of den, one
// 32-bit division (den != 0). Saturates at +-2^40 (beyond any duty).
constexpr std::int64_t approx_div(std::int64_t num, std::int64_t den, int up = 0) {
  int sn = 0, sd = 0;  // |num| >> sn < 2^31, |den| >> sd in [2^15, 2^16)
  const std::uint32_t q32 =
      fx::top_bits(fx::magnitude(num), 31, sn) / fx::top_bits(fx::magnitude(den), 16, sd);
  const int shift = sn - sd + up;  // num * 2^up / den ~= q32 * 2^shift
  std::uint64_t q;
  if (shift >= 0) {
    q = shift >= 24 ? (std::uint64_t{1} << 40) : fx::shl64(q32, static_cast<unsigned>(shift));
    if (q > (std::uint64_t{1} << 40)) q = std::uint64_t{1} << 40;
  } else {
    q = shift <= -32 ? 0 : q32 >> -shift;
  }
  const auto sq = static_cast<std::int64_t>(q);
  return (num < 0) != (den < 0) ? -sq : sq;
}

// Narrows [t_lo, t_hi] toward the values c for which round(base + c slope) (L32) can lie in
// [lo, hi]: widened by the approximation's error, so every c it drops is infeasible.
constexpr void line_range(std::int64_t base, std::int64_t slope, std::int64_t lo, std::int64_t hi,
                          std::int64_t& t_lo, std::int64_t& t_hi) {
  const std::int64_t low = lo * (std::int64_t{1} << kLineFrac) - kLineHalf;   // round(v) >= lo
  const std::int64_t high = hi * (std::int64_t{1} << kLineFrac) + kLineHalf;  // round(v) <= hi
  if (slope == 0) {
    if (base < low || base >= high) t_hi = t_lo - 1;
    return;
  }
  std::int64_t a = approx_div(low - base, slope);
  std::int64_t b = approx_div(high - base, slope);
  if (a > b) {
    const std::int64_t tmp = a;
    a = b;
    b = tmp;
  }
  const std::int64_t err_a = (fx::abs64(a) >> 13) + 2;
  const std::int64_t err_b = (fx::abs64(b) >> 13) + 2;
  if (a - err_a > t_lo) t_lo = a - err_a;
  if (b + err_b < t_hi) t_hi = b + err_b;
}

// |e16| for the rounding of an L32 value: round half up, so round(v) = (v + 2^31) >> 32, and
// e = round(v) - v in 2^-16 LSB.
constexpr std::int32_t rounding_error16(std::int64_t v) {
  const auto frac = static_cast<std::int32_t>(static_cast<std::uint32_t>(static_cast<std::uint64_t>(v)));
  return -(frac >> 16);  // frac as signed: v - round(v) in [-2^31, 2^31) * 2^-32
}
constexpr std::int64_t round_line(std::int64_t v) { return (v + kLineHalf) >> kLineFrac; }

// The residual of rounding errors (2^-16 LSB) ea, eb against responses ma, mb (Gamma >> 15):
// |ea ma + eb mb| (L1), below 2^31.
constexpr std::uint32_t residual_of(std::int32_t ea, std::int32_t eb, State ma15, State mb15) {
  const std::int32_t rx = ea * ma15.x_nm + eb * mb15.x_nm;  // |e| <= 2^15, |m15| < 2^14.5
  const std::int32_t ry = ea * ma15.y_nm + eb * mb15.y_nm;
  return static_cast<std::uint32_t>(rx < 0 ? -rx : rx) + static_cast<std::uint32_t>(ry < 0 ? -ry : ry);
}

// Chooses the middle duty c in [t_lo, t_hi]: of the values whose rounded wa(c) and wb(c) lie in
// [lo, hi], the one with the smallest rounding residual. Scans up from the middle, then down,
// each until one is good enough or kLineCandidates / 2 were feasible.
struct LinePick {
  bool ok = false;
  std::int32_t wc = 0, wa = 0, wb = 0;
  std::uint32_t residual = 0;
};

// One direction of the scan: c = c0, c0 + dir, ... within [t_lo, t_hi]. The line values are
// carried as running sums (one 64-bit add per candidate and duty); everything else is 32-bit
// (line_range keeps wa(c), wb(c) within a few hundred LSB of [lo, hi], so the casts are exact).
// True when a good enough value was found.
constexpr bool scan_line(LinePick& best, std::int64_t va, std::int64_t da, std::int64_t vb, std::int64_t db,
                         std::int32_t c0, std::int32_t dir, std::int32_t t_lo, std::int32_t t_hi,
                         std::int32_t lo, std::int32_t hi, State ma15, State mb15,
                         std::uint32_t good_enough) {
  int feasible = 0;
  for (std::int32_t c = c0, left = 2 * kLineCandidates;
       c >= t_lo && c <= t_hi && feasible < kLineCandidates / 2 && left > 0;
       c += dir, va += da, vb += db, --left) {
    const auto ia = static_cast<std::int32_t>(round_line(va));
    const auto ib = static_cast<std::int32_t>(round_line(vb));
    if (ia < lo || ia > hi || ib < lo || ib > hi) continue;
    ++feasible;
    const std::uint32_t r = residual_of(rounding_error16(va), rounding_error16(vb), ma15, mb15);
    if (!best.ok || r < best.residual) best = LinePick{true, c, ia, ib, r};
    if (r <= good_enough) return true;
  }
  return false;
}

constexpr LinePick pick_on_line(std::int64_t wa0, std::int64_t da, std::int64_t wb0, std::int64_t db,
                                std::int64_t t_lo, std::int64_t t_hi, std::int64_t lo, std::int64_t hi,
                                State ma15, State mb15, std::uint32_t good_enough) {
  LinePick best;
  // All Q16 duties here are within +-2^17 (|limit| <= 2^16, |hold| < 2^16).
  const auto lo32 = static_cast<std::int32_t>(lo), hi32 = static_cast<std::int32_t>(hi);
  const auto t_lo32 = static_cast<std::int32_t>(t_lo < lo ? lo : t_lo);
  const auto t_hi32 = static_cast<std::int32_t>(t_hi > hi ? hi : t_hi);
  const std::int32_t mid = t_lo32 + (t_hi32 - t_lo32) / 2;
  const std::int64_t va = wa0 + mid * da, vb = wb0 + mid * db;
  if (scan_line(best, va, da, vb, db, mid, 1, t_lo32, t_hi32, lo32, hi32, ma15, mb15, good_enough))
    return best;
  scan_line(best, va - da, -da, vb - db, -db, mid - 1, -1, t_lo32, t_hi32, lo32, hi32, ma15, mb15,
            good_enough);
  return best;
}

constexpr State shifted15(State v) { return State{v.x_nm >> 15, v.y_nm >> 15}; }

// The end error (frame units, L1) that integer duties (wa, wc, wb) leave on this system, by its
// linear response: what a near miss is judged by.
constexpr std::int64_t end_error(const TrimSystem& t, int up, std::int64_t wa, std::int64_t wc,
                                 std::int64_t wb) {
  const auto coord = [&](std::int32_t z, std::int32_t a, std::int32_t c, std::int32_t b) {
    const std::int64_t sum = wa * a + (t.three ? wc * c : 0) + wb * b;  // < 2^49: Gamma units * Q16
    const std::int64_t v =
        up >= 0 ? fx::shift_round(sum, static_cast<unsigned>(up)) : sum * (std::int64_t{1} << -up);
    return fx::abs64(z + v);
  };
  return coord(t.z0.x_nm, t.ma.x_nm, t.mc.x_nm, t.mb.x_nm) +
         coord(t.z0.y_nm, t.ma.y_nm, t.mc.y_nm, t.mb.y_nm);
}

constexpr std::int64_t clamp64(std::int64_t v, std::int64_t lo, std::int64_t hi) {
  return v < lo ? lo : v > hi ? hi : v;
}

// A near miss (see trim_solve): the reversal tick alone nulling what it can of the end error
// (its least-squares duty, clamped to the limit, the end ticks at the goal's duty); when the
// limit is this close to the hold, one tick of reversal that removes the remaining speed is all
// the move needs. Taken when the end it leaves is within `near` (frame units, L1).
constexpr Trim near_miss(const TrimSystem& t, int up, std::int64_t lo, std::int64_t hi, std::int64_t near,
                         int miss) {
  Trim out;
  out.three = t.three;
  out.status = miss;
  const std::int64_t dot =
      std::int64_t{t.z0.x_nm} * t.ma.x_nm + std::int64_t{t.z0.y_nm} * t.ma.y_nm;  // < 2^62
  const std::int64_t m2 = std::int64_t{t.ma.x_nm} * t.ma.x_nm + std::int64_t{t.ma.y_nm} * t.ma.y_nm;
  if (m2 == 0) return out;
  const std::int64_t w = clamp64(approx_div(-dot, m2, up), lo, hi);  // the end error judges it exactly
  const auto coord = [&](std::int32_t z, std::int32_t m) {
    return fx::abs64(z + scale_pow2(w * m, -up));  // w * m: Gamma units * Q16, < 2^47
  };
  const std::int64_t err = coord(t.z0.x_nm, t.ma.x_nm) + coord(t.z0.y_nm, t.ma.y_nm);
  if (err > near) return out;
  out.status = 0;
  out.wa = static_cast<std::int32_t>(w);  // within [lo, hi]: |w| < 2^17
  // Frame units -> the residual's units (nm * 2^(47 - exp)).
  const auto uerr = static_cast<std::uint64_t>(err);  // >= 0
  out.residual = static_cast<std::int64_t>(
      up + 1 >= 0 ? fx::shl64(uerr, static_cast<unsigned>(up + 1 > 30 ? 30 : up + 1))
                  : fx::shr64(uerr, static_cast<unsigned>(-(up + 1))));
  return out;
}

// |z| 2^up > (|a| + |b| + |c|) w_max: one coordinate of the end beyond what the free ticks can move
// (r < 2^49), exactly for up >= 0 (|z| 2^up > r is |z| > floor(r / 2^up) for an integer |z|), and
// never a false "exceeds" for up < 0.
[[gnu::noinline]] constexpr bool beyond_reach(std::int32_t z, std::int32_t a, std::int32_t b, std::int32_t c,
                                              std::int64_t w_max, int up) {
  const auto r = static_cast<std::uint64_t>(
      static_cast<std::int64_t>(std::uint64_t{fx::magnitude(a)} + fx::magnitude(b) + fx::magnitude(c)) *
      w_max);
  const std::uint64_t az = fx::magnitude(z);
  return up < 0 ? fx::shr64(az, static_cast<unsigned>(-up)) > r
                : az > fx::shr64(r, static_cast<unsigned>(up));
}

// Solves the trims for reversal tick j and end n (see the derivation above). When the exact
// line leaves the limit, the duties clamped to it are still taken if the end they leave is
// within `near` (frame units): a near miss, where the limit is so close to the hold that the
// exact trim asks for an impossibly fine correction (the end is then off by at most `near`).
constexpr Trim trim_solve(const Arcs& a, const Gamma& g, int shift, const TrimSystem& t,
                          std::int64_t good_enough, std::int64_t near) {
  Trim out;
  out.three = t.three;
  const std::int64_t lo = a.w2;
  const std::int64_t hi = a.w1;
  const int up = 46 - g.exp - shift;  // frame -> Gamma units * Q16
  // Necessary condition, no division: the free ticks move each coordinate of the end state by at
  // most the sum of their responses times the largest trim.
  const std::int64_t w_max = -lo > hi ? -lo : hi;  // Q16
  const State mc = t.three ? t.mc : State{};
  if (beyond_reach(t.z0.x_nm, t.ma.x_nm, t.mb.x_nm, mc.x_nm, w_max, up) ||
      beyond_reach(t.z0.y_nm, t.ma.y_nm, t.mb.y_nm, mc.y_nm, w_max, up))
    return out;
  const std::int64_t det = cross(t.ma, t.mb);
  if (det == 0) return out;
  const fx::Reciprocal inv_det{det};
  const unsigned det_bits = fx::bit_length(fx::magnitude(det));
  // wa0, wb0, da, db in L32 (wa0 = -(z0 x mb) / det * 2^(up + 32), da = -(mc x mb) / det * 2^32).
  std::int64_t wa0 = 0, wb0 = 0, da = 0, db = 0;
  if (!solve_cramer(-cross(t.z0, t.mb), inv_det, det_bits, up + kLineFrac, wa0) ||
      !solve_cramer(-cross(t.ma, t.z0), inv_det, det_bits, up + kLineFrac, wb0))
    return out;
  const State ma15 = shifted15(t.ma), mb15 = shifted15(t.mb);
  if (!t.three) {
    const std::int64_t ia = round_line(wa0), ib = round_line(wb0);  // |.| < 2^18 (solve_cramer)
    out.wa = static_cast<std::int32_t>(ia);
    out.wb = static_cast<std::int32_t>(ib);
    if (ia >= lo && ia <= hi && ib >= lo && ib <= hi) {
      out.residual = residual_of(rounding_error16(wa0), rounding_error16(wb0), ma15, mb15);
      out.status = 0;
      return out;
    }
    const int miss = ia > hi ? 1 : ia < lo ? -1 : 2;
    if (near <= 0) return out.status = miss, out;
    return near_miss(t, up, lo, hi, near, miss);
  }
  if (!solve_cramer(-cross(t.mc, t.mb), inv_det, det_bits, kLineFrac, da) ||
      !solve_cramer(-cross(t.ma, t.mc), inv_det, det_bits, kLineFrac, db))
    return out;
  std::int64_t t_lo = lo, t_hi = hi;
  line_range(wa0, da, lo, hi, t_lo, t_hi);
  int miss = 2;
  if (t_lo > t_hi) {
    // No second-last duty brings the reversal trim within the limit: which side?
    const std::int64_t at_mid = wa0 + ((lo + hi) / 2) * da;
    miss = at_mid > hi * (std::int64_t{1} << kLineFrac) ? 1 : -1;
  } else {
    const std::int64_t a_lo = t_lo, a_hi = t_hi;
    line_range(wb0, db, lo, hi, t_lo, t_hi);
    if (t_lo <= t_hi) {
      const LinePick p =
          pick_on_line(wa0, da, wb0, db, t_lo, t_hi, lo, hi, ma15, mb15,
                       good_enough > 0xFFFF'FFFF ? 0xFFFF'FFFFu : static_cast<std::uint32_t>(good_enough));
      if (p.ok) {
        out.wc = p.wc;
        out.wa = p.wa;
        out.wb = p.wb;
        out.residual = p.residual;
        out.status = 0;
        return out;
      }
    }
    t_lo = a_lo;
    t_hi = a_hi;
  }
  if (near <= 0) return out.status = miss, out;
  return near_miss(t, up, lo, hi, near, miss);
}

// ---------------------------------------------------------------------------------------------
// Stage 4: the end search.

// The reversal tick sits in the searched tick or the one before (rarely after).
constexpr std::int32_t kCellOffsets[] = {0, -1, 1};
constexpr int kCells = 3;

// Everything one first sign's end search needs, with the reversal states cached per cell.
struct EndSearch {
  const Model* m;
  Arcs a;
  Gamma g;
  int shift;
  std::uint32_t n1;
  std::int64_t good_enough;
  std::int64_t near;  // a near miss's largest end error, frame units (see trim_solve)
  State after_reversal[kCells]{};
  bool have_reversal[kCells]{};

  constexpr const State& reversal_state(int c) {
    if (!have_reversal[c]) {
      const auto j = static_cast<std::uint32_t>(std::int64_t{n1} + kCellOffsets[c]);
      after_reversal[c] = step_once(*m, m->advance(a.f0, a.eq1, j), 0, 0);
      have_reversal[c] = true;
    }
    return after_reversal[c];
  }
};

// A found trim with where it sits.
struct Found {
  bool ok = false;
  std::uint32_t j = 0, end = 0;
  Trim trim;
};

// Tries the reversal in cell c for end n: status as Trim::status.
template <class Probe>
constexpr int try_cell(EndSearch& es, std::uint32_t end, int c, Found& out, Probe& probe) {
  const std::int64_t jj = std::int64_t{es.n1} + kCellOffsets[c];
  if (jj < 0 || jj + 2 > end) return 2;
  const auto j = static_cast<std::uint32_t>(jj);
  probe.enter(PlanStage::trim_solve);
  const TrimSystem sys = trim_system(*es.m, es.a, es.g, es.reversal_state(c), j, end);
  const Trim t = trim_solve(es.a, es.g, es.shift, sys, es.good_enough, es.near);
  probe.leave(PlanStage::trim_solve);
  if (t.status == 0) {
    out.ok = true;
    out.j = j;
    out.end = end;
    out.trim = t;
  }
  return t.status;
}

// Per end: the searched cell first, then the neighbour the reversal trim points to (the
// earlier one when it points nowhere: the search stops a tick early more often than late),
// then the other one unless the neighbour points back to the first.
template <class Probe>
constexpr bool try_end(EndSearch& es, std::uint32_t end, Found& out, Probe& probe) {
  const int miss = try_cell(es, end, 0, out, probe);
  if (miss == 0) return true;
  const int next = miss == 1 ? 2 : 1;
  const int miss2 = try_cell(es, end, next, out, probe);
  if (miss2 == 0) return true;
  // `next` points back to cell 0: the reversal is in cell 0 and this end is the wrong one.
  if (miss2 == kCellOffsets[0] - kCellOffsets[next]) return false;
  return try_cell(es, end, 3 - next, out, probe) == 0;
}

// The first feasible end in (bad, n_hi], when the ends past it stay feasible: a gallop from bad
// (steps 1, 2, 4, ...) to a feasible end, then a bisection back. At most 2 * 16 ends.
template <class Probe>
constexpr Found gallop_up(EndSearch& es, std::uint32_t bad, std::uint32_t n_hi, Probe& probe) {
  Found found;
  for (std::uint32_t step = 1; bad < n_hi; step *= 2) {
    const std::uint32_t end = bad + step < n_hi ? bad + step : n_hi;
    if (try_end(es, end, found, probe)) {
      std::uint32_t good = end;
      while (good - bad > 1) {
        const std::uint32_t mid = bad + (good - bad) / 2;
        Found f;
        if (try_end(es, mid, f, probe)) {
          found = f;
          good = mid;
        } else {
          bad = mid;
        }
      }
      return found;
    }
    bad = end;
  }
  return found;
}

// The scan for when the estimate was too late: ends from end_lo up to `below` (exclusive), 8
// by 8 then by a gallop. Bounded: at most 8 + 2 * 16 ends.
template <class Probe>
constexpr Found end_scan(EndSearch& es, std::uint32_t n_lo, std::uint32_t below, Probe& probe) {
  Found found;
  if (below <= n_lo) return found;
  const std::uint32_t n_hi = below - 1;
  const std::uint32_t scan_hi = n_hi < n_lo + 7 ? n_hi : n_lo + 7;
  for (std::uint32_t end = n_lo; end <= scan_hi; ++end)
    if (try_end(es, end, found, probe)) return found;
  return gallop_up(es, scan_hi, n_hi, probe);
}

// When the first feasible end leaves a rounding residual above kRefineFactor * good_enough (two
// free ticks, or no good Q16 point on the line), up to kExtraEnds later ends are tried for a
// smaller one.
constexpr int kExtraEnds = 2;
constexpr std::int64_t kRefineFactor = 2;
template <class Probe>
constexpr Found refine_end(EndSearch& es, Found best, Probe& probe) {
  const std::uint32_t first = best.end;
  for (int i = 1; i <= kExtraEnds && best.trim.residual > kRefineFactor * es.good_enough; ++i) {
    Found f;
    if (try_end(es, first + static_cast<std::uint32_t>(i), f, probe) && f.trim.residual < best.trim.residual)
      best = f;
  }
  return best;
}

// The estimated end first (the switch search's interpolation: right, or a tick off, almost
// always), then later ends, then earlier ones; then the rounding refinement.
template <class Probe = NoProbe>
constexpr Found end_search(EndSearch& es, const Switch& sw, Probe&& probe = Probe{}) {
  Found found;
  const std::uint32_t est = sw.end_est;
  if (!try_end(es, est, found, probe)) {
    // Later ends (the estimate a little early), then earlier ones (it was late).
    const std::uint32_t top = sw.end_hi > est + 1 ? sw.end_hi : est + 1;
    found = gallop_up(es, est, top, probe);
    if (!found.ok) found = end_scan(es, sw.end_lo, est - 1, probe);
  }
  if (found.ok) found = refine_end(es, found, probe);
  return found;
}

// ---------------------------------------------------------------------------------------------
// Stage 5, the fallback: braking arcs.

// One braking arc from s (frame): full drive against the motion until the velocity turns; from
// rest, toward the rest on the coil's side of the goal (the first tick sets it moving). Along the
// arc |s| (the distance from the goal) never grows (see the derivation above). `end` is the state
// after `ticks` ticks, the velocity turned.
struct BrakeArc {
  bool ok = false;  // false: the velocity does not turn within the powers
  int drive = 0;    // sign of the duty: -1 for -limit
  std::uint32_t ticks = 0;
  State end{};
};

constexpr BrakeArc brake_arc(const Model& m, const Frame& f, State s) {
  BrakeArc out;
  const bool forward = s.y_nm > 0 || (s.y_nm == 0 && s.x_nm < 0);
  out.drive = forward ? -1 : 1;
  const std::int32_t eq = forward ? f.dev_minus : f.dev_plus;
  // Mirrored so that the motion is forward (brake() searches for y > 0).
  const std::int32_t mirrored_eq = forward ? eq : -eq;
  State c = forward ? s : negate(s);
  std::uint32_t n = 1;  // the tick in which the velocity turns
  if (c.y_nm <= 0) {
    c = step_once(m, c, mirrored_eq, 0);
    ++n;
  }
  unsigned hint = 0;
  const Braking b = brake(m, c, mirrored_eq, hint);
  n += b.ticks;
  if (b.saturated || n >= Model::kMaxArcTicks) return out;
  // The state by the model, as the plan's own arcs are computed; at the turn the single
  // advance may round the velocity to the old side, and one more tick settles it.
  State e = m.advance(s, eq, n);
  if (forward ? e.y_nm > 0 : e.y_nm < 0) {
    e = step_once(m, e, eq, 0);
    ++n;
  }
  out.ok = true;
  out.ticks = n;
  out.end = e;
  return out;
}

// ---------------------------------------------------------------------------------------------
// The profile from a found trim.

// num / den * 2^16 with about 15 significant bits (den != 0, |num|, |den| < 2^32: trim duties).
constexpr std::int64_t signed_ratio_q16(std::int64_t num, std::int64_t den) {
  const auto q = static_cast<std::int64_t>(ratio_q16(static_cast<std::uint32_t>(fx::magnitude(num)),
                                                     static_cast<std::uint32_t>(fx::magnitude(den))));
  return (num < 0) != (den < 0) ? -q : q;
}

// Braking arcs before the one-reversal move, at most (the fallback, see plan_optimal), and the
// ones a plan has: their signs (+1: +limit) and lengths.
constexpr int kMaxBrakingArcs = 3;
struct Braked {
  int count = 0;
  std::uint32_t ticks = 0;  // all of them
  std::int8_t sign[kMaxBrakingArcs]{};
  std::uint32_t length[kMaxBrakingArcs]{};
};

// The plan: the braking arcs `pre` (none for the time-optimal move), the last merged with arc 1
// when they drive alike, then the one-reversal move; its instants count from the start. When the
// stages do not fit the profile, its last stage is not the hold (length 0): the caller checks.
constexpr OptimalPlan make_plan(const Arcs& a, Duty limit, Duty hold, std::int32_t goal_nm, const Found& f,
                                const Braked& pre = Braked{}) {
  OptimalPlan out;
  out.hold = hold;
  out.goal_nm = goal_nm;
  out.first_sign = static_cast<std::int8_t>(pre.count > 0 ? pre.sign[0] : a.sign);
  const Trim& t = f.trim;
  const std::uint32_t mid_reverse = f.end - f.j - (t.three ? 3 : 2);
  const auto real = [&](std::int64_t w) {
    return Duty::from_q16(static_cast<std::int32_t>(hold.q16() + a.sign * w));
  };
  const auto drive = [limit](int sign) { return sign > 0 ? limit : -limit; };
  std::uint32_t arc1 = f.j;
  for (int i = 0; i < pre.count; ++i) {
    std::uint32_t n = pre.length[i];
    if (i + 1 == pre.count && pre.sign[i] == a.sign) {
      n += arc1;
      arc1 = 0;
    }
    out.profile.push(drive(pre.sign[i]), Ticks{n});
  }
  if (arc1 > 0) out.profile.push(drive(a.sign), Ticks{arc1});
  out.profile.push(real(t.wa), Ticks{1});
  if (mid_reverse > 0) out.profile.push(drive(-a.sign), Ticks{mid_reverse});
  if (t.three) out.profile.push(real(t.wc), Ticks{1});
  out.profile.push(real(t.wb), Ticks{1});
  out.profile.push(hold, Ticks{0});
  out.switch_tick = pre.ticks + f.j;
  out.end_tick = pre.ticks + f.end;
  out.trim1 = real(t.wa);
  out.trim2 = real(t.wb);
  // Effective instants: the time spent at arc 1 in the reversal tick moves the reversal; the
  // time spent at the goal's duty in the trailing free ticks moves the end.
  out.switch_q16 = (std::int64_t{out.switch_tick} << 16) + signed_ratio_q16(t.wa - a.w2, a.w1 - a.w2);
  out.end_q16 = (std::int64_t{out.end_tick} << 16) - (t.three ? signed_ratio_q16(a.w2 - t.wc, a.w2) : 0) -
                signed_ratio_q16(a.w2 - t.wb, a.w2);
  return out;
}

}  // namespace planner
}  // namespace ldm
