// One step of the Dormand-Prince 5(4) pair for a small autonomous ODE system, with the
// embedded error estimate the caller uses for step-size control (private to host/plant).
#pragma once

#include <array>
#include <cstddef>

namespace ldm::host::detail {

template <std::size_t N>
using Vec = std::array<double, N>;

template <std::size_t N>
struct DormandPrinceStep {
  Vec<N> y;      // fifth-order solution at t + h
  Vec<N> dydt;   // f(y): the first stage of the next step (first same as last)
  Vec<N> error;  // fifth- minus fourth-order solution: the local error estimate
};

// y_i = y0_i + h * sum_j a_j k_j_i, the stage combination every line below needs.
template <std::size_t N, std::size_t M>
Vec<N> combine(const Vec<N>& y0, double h, const std::array<double, M>& a,
               const std::array<const Vec<N>*, M>& k) {
  Vec<N> out = y0;
  for (std::size_t i = 0; i < N; ++i) {
    double sum = 0.0;
    for (std::size_t j = 0; j < M; ++j) sum += a[j] * (*k[j])[i];
    out[i] += h * sum;
  }
  return out;
}

// k1 = f(y0) is passed in so that an accepted step's last stage can be reused.
template <std::size_t N, class Rhs>
DormandPrinceStep<N> dormand_prince_step(const Rhs& f, const Vec<N>& y0, const Vec<N>& k1, double h) {
  // Dormand & Prince (1980) coefficients; the fifth-order weights equal the last stage's row.
  const Vec<N> k2 = f(combine<N, 1>(y0, h, {1.0 / 5.0}, {&k1}));
  const Vec<N> k3 = f(combine<N, 2>(y0, h, {3.0 / 40.0, 9.0 / 40.0}, {&k1, &k2}));
  const Vec<N> k4 = f(combine<N, 3>(y0, h, {44.0 / 45.0, -56.0 / 15.0, 32.0 / 9.0}, {&k1, &k2, &k3}));
  const Vec<N> k5 = f(combine<N, 4>(
      y0, h, {19372.0 / 6561.0, -25360.0 / 2187.0, 64448.0 / 6561.0, -212.0 / 729.0}, {&k1, &k2, &k3, &k4}));
  const Vec<N> k6 = f(combine<N, 5>(
      y0, h, {9017.0 / 3168.0, -355.0 / 33.0, 46732.0 / 5247.0, 49.0 / 176.0, -5103.0 / 18656.0},
      {&k1, &k2, &k3, &k4, &k5}));
  DormandPrinceStep<N> step;
  step.y = combine<N, 5>(y0, h, {35.0 / 384.0, 500.0 / 1113.0, 125.0 / 192.0, -2187.0 / 6784.0, 11.0 / 84.0},
                         {&k1, &k3, &k4, &k5, &k6});
  step.dydt = f(step.y);
  // b5 - b4 for stages 1, 3, 4, 5, 6, 7 (stage 2 has weight 0 in both).
  const Vec<N> zero{};
  step.error = combine<N, 6>(
      zero, h,
      {71.0 / 57600.0, -71.0 / 16695.0, 71.0 / 1920.0, -17253.0 / 339200.0, 22.0 / 525.0, -1.0 / 40.0},
      {&k1, &k3, &k4, &k5, &k6, &step.dydt});
  return step;
}

}  // namespace ldm::host::detail
