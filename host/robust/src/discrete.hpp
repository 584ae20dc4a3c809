// The exact zero-order-hold discrete model of one plant on the tick, in the coordinates the
// LPs of host/robust work in (internal to the library: minimax.cpp and staged.cpp).
#pragma once

#include <algorithm>
#include <array>
#include <cmath>

#include "ldm/robust/minimax.hpp"

namespace ldm::robust::detail {

// The LP works in coordinates normalised by the move, x / target and (v / w) / target, so that
// every entry is of order one whatever the plant and the move.
using Vec2 = std::array<double, 2>;
struct Mat2 {
  double a11, a12, a21, a22;
  Vec2 operator*(const Vec2& e) const { return {a11 * e[0] + a12 * e[1], a21 * e[0] + a22 * e[1]}; }
};

// One plant on the tick: e_{k+1} = Ad e_k + Bd u_k in the normalised coordinates.
struct Discrete {
  Mat2 ad{};
  Vec2 bd{};  // per unit duty
};

using Mat3 = std::array<std::array<double, 3>, 3>;

inline Mat3 mul(const Mat3& p, const Mat3& q) {
  Mat3 r{};
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j)
      for (int k = 0; k < 3; ++k) r[i][j] += p[i][k] * q[k][j];
  return r;
}

// exp(m) by scaling and squaring: m / 2^s has norm <= 1/4, where 20 Taylor terms leave an error
// far below double's rounding.
inline Mat3 expm(Mat3 m) {
  double norm = 0.0;
  for (const auto& row : m) norm = std::max(norm, std::abs(row[0]) + std::abs(row[1]) + std::abs(row[2]));
  int s = 0;
  while (norm > 0.25) {
    norm /= 2.0;
    ++s;
  }
  const double scale = std::ldexp(1.0, -s);
  for (auto& row : m)
    for (double& e : row) e *= scale;
  Mat3 sum{{{1, 0, 0}, {0, 1, 0}, {0, 0, 1}}};
  Mat3 term = sum;
  for (int n = 1; n <= 20; ++n) {
    term = mul(term, m);
    for (auto& row : term)
      for (double& e : row) e /= n;
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j) sum[i][j] += term[i][j];
  }
  for (int i = 0; i < s; ++i) sum = mul(sum, sum);
  return sum;
}

// The zero-order hold of one tick from exp([[A, B], [0, 0]] h), in the normalised coordinates
// (x / target, v / (w target)): there A = w [[0, 1], [-1, -2 zeta]], B = (0, w g / target).
inline Discrete discretise(const PlantSample& p, double tick_s, double target_m) {
  const double w = p.omega_rad_s;
  const Mat3 m{{{0.0, w * tick_s, 0.0},
                {-w * tick_s, -2.0 * p.zeta * w * tick_s, w * tick_s * p.gain_m_per_duty / target_m},
                {0.0, 0.0, 0.0}}};
  const Mat3 e = expm(m);
  return Discrete{Mat2{e[0][0], e[0][1], e[1][0], e[1][1]}, Vec2{e[0][2], e[1][2]}};
}

}  // namespace ldm::robust::detail
