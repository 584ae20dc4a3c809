// The identification's input edge under attack: seeded random mutations of good recordings (a
// position step response and a coil-current one, as ldm-sim's CSV) fed to the parsers, the
// checks and the fits. Whatever the text, each stage either refuses with one line naming the
// problem, or accepts values that the next stage may rely on; a fit that succeeds reports a model
// within the firmware's range with finite, non-negative standard errors. Nothing throws.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <initializer_list>
#include <random>
#include <string>
#include <string_view>
#include <vector>

#include "ldm/identify/current.hpp"
#include "ldm/identify/identify.hpp"

namespace {

using namespace ldm::identify;

// A step from rest, 2 ms of a 30 % duty then 20 %, sampled at 1 ms: omega 40 rad/s, zeta 0.5.
std::string position_csv() {
  const std::size_t n = 120;
  std::vector<double> duty(n, 0.2);
  for (std::size_t k = 0; k < 2; ++k) duty[k] = 0.3;
  const std::vector<double> x = simulate(40.0, 0.5, 0.01, 0.0, 1e-3, 0.0, duty, n);
  std::string out = "t_s,x_m,v_mps,duty,current_a\n";
  char line[160];
  for (std::size_t k = 0; k < n; ++k) {
    std::snprintf(line, sizeof line, "%.6g,%.9g,0,%.6g,0\n", static_cast<double>(k) * 1e-3, x[k],
                  k == 0 ? 0.0 : duty[k - 1]);
    out += line;
  }
  return out;
}

// The coil's current for the same duty, at 100 us: a resonance the back-EMF makes visible.
std::string current_csv() {
  const std::size_t n = 400;
  std::vector<double> duty(n, 0.25);
  for (std::size_t k = 0; k < 20; ++k) duty[k] = 0.5;
  const std::vector<double> i = simulate_current(40.0, 0.3, 100.0, 3.6, 1e-3, 0.0, 12.0, 1e-4, 0.0, duty, n);
  std::string out = "t_s,duty,current_a\n";
  char line[160];
  for (std::size_t k = 0; k < n; ++k) {
    std::snprintf(line, sizeof line, "%.6g,%.6g,%.9g\n", static_cast<double>(k) * 1e-4,
                  k == 0 ? 0.0 : duty[k - 1], i[k]);
    out += line;
  }
  return out;
}

// One edit, or two to six: a span deleted, a token inserted, the text cut short, a line repeated or
// dropped, a header field dropped or moved, a field replaced by an extreme.
std::string mutate(std::string t, std::mt19937& rng) {
  static const char* const tokens[] = {
      ",",  "-",  "e",  "nan", "inf", "-inf", "1e308", "1e-320", "-0",   " ",
      "\t", "\n", "\r", "\"",  ".",   "+",    ",,",    "0x10",   "\n\n", "99999999999999999999999999999"};
  static const char* const extremes[] = {"1e300", "-1e300", "0", "5", "-5", "1e-300", "", "nan"};
  const auto pick = [&](std::size_t n) { return static_cast<std::size_t>(rng() % (n == 0 ? 1 : n)); };
  // Split at `sep`, and joined again.
  const auto split = [](const std::string& s, char sep) {
    std::vector<std::string> v;
    std::size_t start = 0;
    for (;;) {
      const std::size_t end = s.find(sep, start);
      v.push_back(s.substr(start, end == std::string::npos ? std::string::npos : end - start));
      if (end == std::string::npos) break;
      start = end + 1;
    }
    return v;
  };
  const auto join = [](const std::vector<std::string>& v, char sep) {
    std::string s;
    for (std::size_t i = 0; i < v.size(); ++i) {
      if (i > 0) s += sep;
      s += v[i];
    }
    return s;
  };
  // Mostly one edit, so that many mutants get past the parser to the check and the fit.
  const int edits = rng() % 4 == 0 ? 2 + static_cast<int>(rng() % 5) : 1;
  for (int e = 0; e < edits; ++e) {
    std::vector<std::string> lines = split(t, '\n');
    switch (rng() % 7) {
      case 0:
        if (!t.empty()) {
          const std::size_t at = pick(t.size());
          t.erase(at, 1 + pick(20));
        }
        break;
      case 1: t.insert(pick(t.size() + 1), tokens[pick(std::size(tokens))]); break;
      case 2: t.resize(pick(t.size() + 1)); break;
      case 3:
        if (lines.size() > 2) {
          lines.insert(lines.begin() + static_cast<long>(pick(lines.size())), lines[pick(lines.size())]);
          t = join(lines, '\n');
        }
        break;
      case 4:
        if (lines.size() > 2) {
          const std::size_t at = 1 + pick(lines.size() - 1);
          lines.erase(lines.begin() + static_cast<long>(at),
                      lines.begin() + static_cast<long>(std::min(lines.size(), at + 1 + pick(100))));
          t = join(lines, '\n');
        }
        break;
      case 5: {
        std::string& h = lines[0];
        const std::size_t comma = h.find(',');
        if (comma != std::string::npos) h = h.substr(comma + 1) + (rng() % 2 ? "," + h.substr(0, comma) : "");
        t = join(lines, '\n');
        break;
      }
      default:
        if (lines.size() > 1) {
          std::string& l = lines[1 + pick(lines.size() - 1)];
          std::vector<std::string> f = split(l, ',');
          f[pick(f.size())] = extremes[pick(std::size(extremes))];
          l = join(f, ',');
          t = join(lines, '\n');
        }
        break;
    }
  }
  return t;
}

bool one_line(const std::string& s) { return !s.empty() && s.find('\n') == std::string::npos; }

bool finite_and_increasing(const std::vector<double>& t) {
  for (std::size_t k = 0; k < t.size(); ++k) {
    if (!std::isfinite(t[k]) || (k > 0 && !(t[k] > t[k - 1]))) return false;
  }
  return true;
}

bool all_finite(const std::vector<double>& v) {
  for (const double x : v)
    if (!std::isfinite(x)) return false;
  return true;
}

// The recordings' two kinds, as the sweep drives them.
struct PositionKind {
  using Rec = Recording;
  static constexpr const char* name = "identify_position";
  static std::string parse(std::string_view text, Rec& r) { return parse_csv(text, r); }
  static const std::vector<double>& signal(const Rec& r) { return r.x_m; }
  static std::string check_it(const Rec& r) { return check(r); }
  static Result fit(const Rec& r) { return identify(r); }
  // A fit that succeeds: within the firmware's range, its intervals around the estimates.
  static void expect_in_range(const Fit& f) {
    EXPECT_GE(f.zeta.value, 0.0);
    EXPECT_LE(f.zeta.value, 1.5);
    EXPECT_TRUE(std::isfinite(f.gain_m_per_duty.value));
    expect_estimates(f, {&f.omega_rad_s, &f.zeta, &f.gain_m_per_duty});
  }
  template <class F>
  static void expect_estimates(const F& f, std::initializer_list<const Estimate*> estimates) {
    EXPECT_GE(f.omega_rad_s.value, 5.0);
    EXPECT_LE(f.omega_rad_s.value, 500.0);
    for (const Estimate* e : estimates) {
      EXPECT_TRUE(std::isfinite(e->std_error) && e->std_error >= 0.0) << e->std_error;
      EXPECT_LE(e->low, e->value);
      EXPECT_GE(e->high, e->value);
    }
  }
};

struct CurrentKind {
  using Rec = CurrentRecording;
  static constexpr const char* name = "identify_current";
  static CurrentOptions options() {
    CurrentOptions o;
    o.supply_v = 12.0;
    return o;
  }
  static std::string parse(std::string_view text, Rec& r) { return parse_current_csv(text, r); }
  static const std::vector<double>& signal(const Rec& r) { return r.current_a; }
  static std::string check_it(const Rec& r) { return check_current(r, options()); }
  static CurrentResult fit(const Rec& r) { return identify_current(r, options()); }
  static void expect_in_range(const CurrentFit& f) {
    EXPECT_TRUE(std::isfinite(f.zeta.value));
    PositionKind::expect_estimates(f, {&f.omega_rad_s, &f.zeta});
  }
};

// `cases` mutants of `good` (seeded): each refused with one line by the parser, the check or the
// fit, or fitted to a model in range; what the parser accepts has equal lengths and finite values.
template <class Kind>
void sweep(const std::string& good, std::uint32_t seed, int cases) {
  {  // the base recording itself fits: the mutants start from something that works
    typename Kind::Rec r;
    ASSERT_EQ(Kind::parse(good, r), "");
    const auto fit = Kind::fit(r);
    ASSERT_TRUE(fit.ok()) << fit.error;
    EXPECT_NEAR(fit.fit.omega_rad_s.value, 40.0, 0.1);
  }
  std::mt19937 rng{seed};
  int refused = 0, fitted = 0, bad = 0;
  for (int c = 0; c < cases; ++c) {
    const std::string text = mutate(good, rng);
    typename Kind::Rec r;
    std::string why = Kind::parse(text, r);
    if (why.empty()) {
      EXPECT_EQ(r.t_s.size(), Kind::signal(r).size()) << text;
      EXPECT_EQ(r.t_s.size(), r.duty.size()) << text;
      EXPECT_TRUE(all_finite(r.t_s) && all_finite(Kind::signal(r)) && all_finite(r.duty) &&
                  std::isfinite(r.duty_before));
      why = Kind::check_it(r);
      if (why.empty()) {
        EXPECT_TRUE(finite_and_increasing(r.t_s)) << text;
      }
    }
    if (!why.empty()) {
      ++refused;
      bad += one_line(why) ? 0 : 1;
      EXPECT_TRUE(one_line(why)) << "'" << why << "' for\n" << text;
      continue;
    }
    const auto fit = Kind::fit(r);
    if (!fit.ok()) {
      bad += one_line(fit.error) ? 0 : 1;
      EXPECT_TRUE(one_line(fit.error)) << "'" << fit.error << "'";
      continue;
    }
    ++fitted;
    Kind::expect_in_range(fit.fit);
  }
  std::printf("figure %s_mutants %d cases (limit >= 1000)\n", Kind::name, cases);
  std::printf("  %d refused by the parser or the check, %d fitted, %d refused by the fit\n", refused, fitted,
              cases - refused - fitted);
  std::printf("figure %s_mutant_errors_not_one_line %d cases (limit 0)\n", Kind::name, bad);
  EXPECT_GT(refused, cases / 4) << "the mutations hardly break anything: they prove little";
  EXPECT_GT(fitted, 0) << "no mutant reached the fit";
}

TEST(IdentifyMutations, PositionRecordingsGetOneLineOrAModelInRange) {
  sweep<PositionKind>(position_csv(), 11, 1000);
}

TEST(IdentifyMutations, CurrentRecordingsGetOneLineOrAModelInRange) {
  sweep<CurrentKind>(current_csv(), 12, 1000);
}

}  // namespace
