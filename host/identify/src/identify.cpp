// Output-error identification of omega, zeta, gain (and the sensor's offset, and the coil's lag)
// on the exact zero-order-hold model: the checks of the recording, the discrete model and its
// derivatives, the starts (ARX fits, a grid) and Levenberg-Marquardt, the F-test of the lag, the
// standard errors.
#include "ldm/identify/identify.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <complex>
#include <cstdio>
#include <limits>
#include <numeric>
#include <optional>
#include <utility>

#include "common.hpp"

namespace ldm::identify {
namespace {

using detail::cholesky_solve;
using detail::expm;
using detail::fmt;
using detail::Mat;
using detail::mul;
using detail::NormalEquations;

// "" for 1, "2nd ", "4th ", "32nd ", ...: the decimation of an ARX start, for its name.
std::string ordinal(std::size_t n) {
  if (n == 1) return "";
  const std::size_t tens = n % 100, ones = n % 10;
  const char* suffix = tens >= 11 && tens <= 13 ? "th"
                       : ones == 1              ? "st"
                       : ones == 2              ? "nd"
                       : ones == 3              ? "rd"
                                                : "th";
  return std::to_string(n) + suffix + " ";
}

// One sample interval of the model: s_{k+1} = A s_k + b u_k for the state s = (x, v) (x without
// the offset).
struct Step {
  double a00 = 0, a01 = 0, a10 = 0, a11 = 0, b0 = 0, b1 = 0;
};

// The augmented generator h [[A, B], [0, 0]] of the model, A = [[0, 1], [-w^2, -2 zeta w]],
// B = (0, w^2 g): its exponential is the interval's [[Ad, Bd], [0, 1]].
Mat<3> generator(double w, double zeta, double g, double h) {
  return Mat<3>{{{0.0, h, 0.0}, {-w * w * h, -2.0 * zeta * w * h, w * w * g * h}, {0.0, 0.0, 0.0}}};
}

Step step_of(const Mat<3>& e) { return Step{e[0][0], e[0][1], e[1][0], e[1][1], e[0][2], e[1][2]}; }

Step discretise(double w, double zeta, double g, double h) { return step_of(expm(generator(w, zeta, g, h))); }

// The interval and its derivatives in omega, zeta and gain: the derivative of exp(M) along dM is
// the upper right block of exp([[M, dM], [0, M]]) (Van Loan).
struct StepWithDerivatives {
  Step step;
  std::array<Step, 3> d;  // d/d omega, d/d zeta, d/d gain
};

StepWithDerivatives discretise_with_derivatives(double w, double zeta, double g, double h) {
  const Mat<3> m = generator(w, zeta, g, h);
  const std::array<Mat<3>, 3> dm{
      Mat<3>{{{0, 0, 0}, {-2.0 * w * h, -2.0 * zeta * h, 2.0 * w * g * h}, {0, 0, 0}}},
      Mat<3>{{{0, 0, 0}, {0, -2.0 * w * h, 0}, {0, 0, 0}}},
      Mat<3>{{{0, 0, 0}, {0, 0, w * w * h}, {0, 0, 0}}},
  };
  StepWithDerivatives out;
  out.step = step_of(expm(m));
  for (std::size_t p = 0; p < 3; ++p) {
    Mat<6> big{};
    for (std::size_t i = 0; i < 3; ++i)
      for (std::size_t j = 0; j < 3; ++j) {
        big[i][j] = m[i][j];
        big[i + 3][j + 3] = m[i][j];
        big[i][j + 3] = dm[p][i][j];
      }
    const Mat<6> e = expm(big);
    Mat<3> de{};
    for (std::size_t i = 0; i < 3; ++i)
      for (std::size_t j = 0; j < 3; ++j) de[i][j] = e[i][j + 3];
    out.d[p] = step_of(de);
  }
  return out;
}

// ---- The model with the coil's lag ----
// The state s = (x, v, i): i the coil's current in units of duty (i = u at rest), driving the
// mechanics as u does without the lag, x'' + 2 zeta w x' + w^2 x = w^2 g i, and following the duty
// through tau i' = u - i. tau = 0 is the second-order model (i = u over each interval).
struct Step3 {
  Mat<3> a{};
  std::array<double, 3> b{};
};

// The interval and its derivatives in omega, zeta, gain and tau (the model's parameters).
struct Discrete {
  Step3 step;
  std::array<Step3, 4> d{};  // d/d omega, d/d zeta, d/d gain, d/d tau
};

// Where each model parameter sits in theta.
constexpr std::array<std::size_t, 4> kModelParameter{omega, zeta, gain, coil_tau};

// The spectral radius of the mechanics' A = [[0, 1], [-w^2, -2 zeta w]]: w, or the fast pole
// w (zeta + sqrt(zeta^2 - 1)) when overdamped.
double mechanical_radius(double w, double zeta) {
  return std::fabs(zeta) <= 1.0 ? w : w * (std::fabs(zeta) + std::sqrt(zeta * zeta - 1.0));
}

using Mat2 = Mat<2>;
using Vec2 = std::array<double, 2>;

Mat2 inverse2(const Mat2& m) {
  const double det = m[0][0] * m[1][1] - m[0][1] * m[1][0];
  return Mat2{{{m[1][1] / det, -m[0][1] / det}, {-m[1][0] / det, m[0][0] / det}}};
}
Vec2 apply(const Mat2& m, const Vec2& v) {
  return Vec2{m[0][0] * v[0] + m[0][1] * v[1], m[1][0] * v[0] + m[1][1] * v[1]};
}
Vec2 add(const Vec2& p, const Vec2& q, double f = 1.0) { return Vec2{p[0] + f * q[0], p[1] + f * q[1]}; }

// The interval assembled from the mechanics' (E = e^{Ah}, Bd) and the coil's: over [0, h] the
// current is u + (i_k - u) e^{-t/tau}, so s_{k+1} = E s_k + Bd u + c (i_k - u) and i_{k+1} =
// u + p (i_k - u), with p = e^{-h/tau} and c = int_0^h e^{A(h-t)} B e^{-t/tau} dt = tau (I + tau
// A)^-1 (E - p I) B (A and I + tau A commute). Exact for any tau >= 0 (c = p = 0 at tau = 0, the
// second-order model), and used while tau rho(A) <= 1/2, where I + tau A is well conditioned and
// the formula stays accurate as tau -> 0 (the block exponential would need h / tau). With N =
// (I + tau A)^-1, q = (E - p I) B: dc/dtau = N (N q - (p h / tau) B) and, for omega, zeta and the
// gain, dc = tau N (dE B + (E - p I) dB - tau dA N q).
Discrete lag_closed_form(double w, double zeta, double g, double tau, double h, bool derivatives) {
  const StepWithDerivatives mech = derivatives ? discretise_with_derivatives(w, zeta, g, h)
                                               : StepWithDerivatives{discretise(w, zeta, g, h), {}};
  const Vec2 bc{0.0, w * w * g};
  const double p = tau > 0.0 ? std::exp(-h / tau) : 0.0;
  const Mat2 n = inverse2(Mat2{{{1.0, tau}, {-tau * w * w, 1.0 - 2.0 * zeta * w * tau}}});
  const auto e_of = [](const Step& s) { return Mat2{{{s.a00, s.a01}, {s.a10, s.a11}}}; };
  const Mat2 e = e_of(mech.step);
  const Mat2 f{{{e[0][0] - p, e[0][1]}, {e[1][0], e[1][1] - p}}};
  const Vec2 q = apply(f, bc);
  const Vec2 nq = apply(n, q);
  const Vec2 c{tau * nq[0], tau * nq[1]};
  const auto assemble = [](const Mat2& e2, const Vec2& bd, const Vec2& c2, double p2, double dp_extra) {
    // dp_extra: the derivative of 1 - p's p when assembling a derivative (0 for the step itself).
    Step3 s;
    s.a = Mat<3>{{{e2[0][0], e2[0][1], c2[0]}, {e2[1][0], e2[1][1], c2[1]}, {0.0, 0.0, p2}}};
    s.b = {bd[0] - c2[0], bd[1] - c2[1], dp_extra};
    return s;
  };
  Discrete out;
  out.step = assemble(e, Vec2{mech.step.b0, mech.step.b1}, c, p, 1.0 - p);
  if (!derivatives) return out;
  const std::array<Mat2, 3> da{Mat2{{{0.0, 0.0}, {-2.0 * w, -2.0 * zeta}}},
                               Mat2{{{0.0, 0.0}, {0.0, -2.0 * w}}}, Mat2{}};
  const std::array<Vec2, 3> db{Vec2{0.0, 2.0 * w * g}, Vec2{0.0, 0.0}, Vec2{0.0, w * w}};
  for (std::size_t k = 0; k < 3; ++k) {
    const Mat2 de = e_of(mech.d[k]);
    Vec2 inner = add(apply(de, bc), apply(f, db[k]));
    inner = add(inner, apply(da[k], nq), -tau);
    const Vec2 ninner = apply(n, inner);
    out.d[k] =
        assemble(de, Vec2{mech.d[k].b0, mech.d[k].b1}, Vec2{tau * ninner[0], tau * ninner[1]}, 0.0, 0.0);
  }
  // p h / tau and p h / tau^2 vanish as tau -> 0 (p faster than any power); guarded so that an
  // underflowed p does not meet an overflowed h / tau^2.
  const double ph_tau = p > 0.0 ? p * h / tau : 0.0;
  const double dp = p > 0.0 ? ph_tau / tau : 0.0;
  const Vec2 dc = apply(n, add(nq, bc, -ph_tau));
  out.d[3] = assemble(Mat2{}, Vec2{0.0, 0.0}, dc, dp, -dp);
  return out;
}

// The same by the block exponential of h [[A3, B3], [0, 0]] on the state (x, v, i), A3 =
// [[0, 1, 0], [-w^2, -2 zeta w, w^2 g], [0, 0, -1/tau]], B3 = (0, 0, 1/tau), its derivatives by
// Van Loan's block exponential: for tau rho(A) > 1/2, where h / tau < 2 h rho(A) is moderate.
Discrete lag_block_exponential(double w, double zeta, double g, double tau, double h, bool derivatives) {
  const Mat<4> m{{{0.0, h, 0.0, 0.0},
                  {-w * w * h, -2.0 * zeta * w * h, w * w * g * h, 0.0},
                  {0.0, 0.0, -h / tau, h / tau},
                  {0.0, 0.0, 0.0, 0.0}}};
  const auto step_of4 = [](const Mat<4>& e) {
    Step3 s;
    for (std::size_t i = 0; i < 3; ++i) {
      for (std::size_t j = 0; j < 3; ++j) s.a[i][j] = e[i][j];
      s.b[i] = e[i][3];
    }
    return s;
  };
  Discrete out;
  out.step = step_of4(expm(m));
  if (!derivatives) return out;
  const double t2 = h / (tau * tau);
  const std::array<Mat<4>, 4> dm{
      Mat<4>{{{0, 0, 0, 0}, {-2.0 * w * h, -2.0 * zeta * h, 2.0 * w * g * h, 0}, {0, 0, 0, 0}, {0, 0, 0, 0}}},
      Mat<4>{{{0, 0, 0, 0}, {0, -2.0 * w * h, 0, 0}, {0, 0, 0, 0}, {0, 0, 0, 0}}},
      Mat<4>{{{0, 0, 0, 0}, {0, 0, w * w * h, 0}, {0, 0, 0, 0}, {0, 0, 0, 0}}},
      Mat<4>{{{0, 0, 0, 0}, {0, 0, 0, 0}, {0, 0, t2, -t2}, {0, 0, 0, 0}}},
  };
  for (std::size_t p = 0; p < 4; ++p) {
    Mat<8> big{};
    for (std::size_t i = 0; i < 4; ++i)
      for (std::size_t j = 0; j < 4; ++j) {
        big[i][j] = m[i][j];
        big[i + 4][j + 4] = m[i][j];
        big[i][j + 4] = dm[p][i][j];
      }
    const Mat<8> e = expm(big);
    Mat<4> de{};
    for (std::size_t i = 0; i < 4; ++i)
      for (std::size_t j = 0; j < 4; ++j) de[i][j] = e[i][j + 4];
    out.d[p] = step_of4(de);
  }
  return out;
}

Discrete discretise3(double w, double zeta, double g, double tau, double h, bool derivatives) {
  if (tau * mechanical_radius(w, zeta) <= 0.5) return lag_closed_form(w, zeta, g, tau, h, derivatives);
  return lag_block_exponential(w, zeta, g, tau, h, derivatives);
}

using Vec = std::array<double, kParameters>;
using MatP = Mat<kParameters>;

// The recording as the fit uses it: n samples h apart, u[k] over interval k.
struct Data {
  const std::vector<double>& x;
  const std::vector<double>& u;
  double u_before;
  double h;
  std::size_t n;
  double x_mean;  // for sums of squares without cancellation
};

// The residual sum of squares at theta = (omega, zeta, gain, offset, tau), and with `jacobian`
// the normal equations J^T J and J^T r of the model's prediction (r = x - prediction), for all
// five parameters (the fit holds some fixed). Residuals into `residuals`, and with `jacobian` the
// Jacobian's rows (one per sample) into `rows`, when given. NaN when the response is not finite.
struct Evaluation {
  double rss = 0.0;
  MatP jtj{};
  Vec jtr{};
};

Evaluation evaluate(const Data& d, const Vec& theta, bool jacobian, std::vector<double>* residuals = nullptr,
                    std::vector<Vec>* rows = nullptr) {
  Evaluation ev;
  const double g = theta[gain], off = theta[offset];
  const Discrete sd = discretise3(theta[omega], theta[zeta], g, theta[coil_tau], d.h, jacobian);
  const Step3& st = sd.step;
  // At rest, held by the duty before: x = g u_before, v = 0, i = u_before.
  std::array<double, 3> s{g * d.u_before, 0.0, d.u_before};
  // The sensitivities of s to the model's parameters (omega, zeta, gain, tau); the offset's is 1
  // on the prediction.
  std::array<std::array<double, 3>, 4> sens{};
  sens[2][0] = d.u_before;
  if (residuals) residuals->resize(d.n);
  if (rows) rows->resize(d.n);
  const auto step = [](const Step3& m, const std::array<double, 3>& y, double u) {
    std::array<double, 3> out{};
    for (std::size_t i = 0; i < 3; ++i)
      out[i] = m.a[i][0] * y[0] + m.a[i][1] * y[1] + m.a[i][2] * y[2] + m.b[i] * u;
    return out;
  };
  for (std::size_t k = 0; k < d.n; ++k) {
    const double r = d.x[k] - (off + s[0]);
    ev.rss += r * r;
    if (residuals) (*residuals)[k] = r;
    if (jacobian) {
      Vec j{};
      for (std::size_t p = 0; p < 4; ++p) j[kModelParameter[p]] = sens[p][0];
      j[offset] = 1.0;
      if (rows) (*rows)[k] = j;
      for (std::size_t a = 0; a < kParameters; ++a) {
        ev.jtr[a] += j[a] * r;
        for (std::size_t b = a; b < kParameters; ++b) ev.jtj[a][b] += j[a] * j[b];
      }
    }
    if (k + 1 == d.n) break;
    const double u = d.u[k];
    if (jacobian) {
      for (std::size_t p = 0; p < 4; ++p) {
        const auto through = step(st, sens[p], 0.0);
        const auto direct = step(sd.d[p], s, u);
        for (std::size_t i = 0; i < 3; ++i) sens[p][i] = through[i] + direct[i];
      }
    }
    s = step(st, s, u);
  }
  for (std::size_t a = 0; a < kParameters; ++a)
    for (std::size_t b = 0; b < a; ++b) ev.jtj[a][b] = ev.jtj[b][a];
  if (!std::isfinite(ev.rss)) ev.rss = std::numeric_limits<double>::quiet_NaN();
  return ev;
}

// For a given (omega, zeta), the gain and offset that fit best (the model is linear in both)
// and the residual they leave. Nothing when the response is not finite or does not determine
// them.
struct Concentrated {
  Vec theta{};
  double rss = 0.0;
};

std::optional<Concentrated> concentrate(const Data& d, double w, double z) {
  // The unit-gain response y (at rest at u_before, no offset): x ~ g y + offset.
  const Step st = discretise(w, z, 1.0, d.h);
  NormalEquations<2> ne;
  double y = d.u_before, v = 0.0, xx = 0.0;
  for (std::size_t k = 0; k < d.n; ++k) {
    const double x = d.x[k] - d.x_mean;
    ne.add({y, 1.0}, x);
    xx += x * x;
    if (k + 1 == d.n) break;
    const double ny = st.a00 * y + st.a01 * v + st.b0 * d.u[k];
    v = st.a10 * y + st.a11 * v + st.b1 * d.u[k];
    y = ny;
  }
  std::array<double, 2> c{};
  if (!std::isfinite(y) || !std::isfinite(v) || !ne.solve(c)) return std::nullopt;
  Concentrated out;
  out.theta = Vec{w, z, c[0], c[1] + d.x_mean, 0.0};
  // The residual of the best fit: |x|^2 - c . b for the least-squares solution (x about its mean;
  // the refinement sums the residuals themselves).
  out.rss = std::max(0.0, xx - c[0] * ne.b[0] - c[1] * ne.b[1]);
  if (!std::isfinite(out.rss)) return std::nullopt;
  return out;
}

// The ARX fit x[j+1] = a1 x[j] + a2 x[j-1] + b1 u[j] + b2 u[j-1] + c on every `dec`-th sample
// (u the mean duty over each coarse interval): omega and zeta from its discrete poles.
std::optional<std::pair<double, double>> arx(const Data& d, std::size_t dec) {
  const std::size_t m = d.n / dec;  // coarse samples x[0], x[dec], ...
  if (m < 8) return std::nullopt;
  const auto coarse_u = [&](std::size_t j) {
    double s = 0.0;
    for (std::size_t i = 0; i < dec; ++i) s += d.u[j * dec + i];
    return s / static_cast<double>(dec);
  };
  NormalEquations<5> ne;
  double u_prev = coarse_u(0);
  for (std::size_t j = 1; j + 1 < m; ++j) {
    const double u = coarse_u(j);
    ne.add({d.x[j * dec], d.x[(j - 1) * dec], u, u_prev, 1.0}, d.x[(j + 1) * dec]);
    u_prev = u;
  }
  std::array<double, 5> c{};
  if (!ne.solve(c)) return std::nullopt;
  // Poles: z^2 - a1 z - a2 = 0, mapped through s = ln(z) / H.
  const double hc = d.h * static_cast<double>(dec);
  const double a1 = c[0], a2 = c[1];
  const double disc = a1 * a1 + 4.0 * a2;
  double w = 0.0, zeta = 0.0;
  if (disc < 0.0) {
    const std::complex<double> pole{a1 / 2.0, std::sqrt(-disc) / 2.0};
    const std::complex<double> s = std::log(pole) / hc;
    w = std::abs(s);
    zeta = -s.real() / w;
  } else {
    const double z1 = (a1 + std::sqrt(disc)) / 2.0, z2 = (a1 - std::sqrt(disc)) / 2.0;
    if (!(z1 > 0.0 && z1 < 1.0 && z2 > 0.0 && z2 < 1.0)) return std::nullopt;
    const double s1 = std::log(z1) / hc, s2 = std::log(z2) / hc;
    w = std::sqrt(s1 * s2);
    zeta = -(s1 + s2) / (2.0 * w);
  }
  if (!std::isfinite(w) || !std::isfinite(zeta) || !(w > 0.0) || !(zeta > 0.0)) return std::nullopt;
  return std::pair{w, zeta};
}

struct Refined {
  Vec theta{};
  Evaluation ev;
  int iterations = 0;
  bool converged = false;
  std::string why;  // when not converged
};

// The normal equations restricted to the free parameters: a fixed one's row and column are
// those of the identity, its right-hand side 0 (its step is 0).
void hold(MatP& a, Vec& b, std::size_t i) {
  for (std::size_t j = 0; j < kParameters; ++j) a[i][j] = a[j][i] = 0.0;
  a[i][i] = 1.0;
  b[i] = 0.0;
}

// Levenberg-Marquardt from theta over omega, zeta, gain, offset and, with fit_tau, the coil's
// tau (else held at theta's), the damping scaled by diag(J^T J) (Marquardt), so the steps do not
// depend on the parameters' units. tau is kept in [0, 1 / omega] (a lag faster than the
// mechanics): a step below 0 is cut back to 0, and at 0 a step that would go below is taken with
// tau held (the bound active). Converged when an accepted step moves the prediction by at most
// 1e-4 of the noise (|J dtheta|^2 <= 1e-8 s^2), or when no step, however short, lowers the
// residual any more (a minimum to rounding).
Refined refine(const Data& d, Vec theta, const Options& options, bool fit_tau) {
  Refined out;
  const double max_w = 3.0 / d.h;  // beyond this the sampled response aliases
  Evaluation ev = evaluate(d, theta, true);
  if (!std::isfinite(ev.rss)) {
    out.why = "the start's response is not finite";
    return out;
  }
  double lambda = 1e-3;
  const double dof = static_cast<double>(d.n - (fit_tau ? kParameters : kParameters - 1));
  for (int it = 1; it <= options.max_iterations; ++it) {
    out.iterations = it;
    Vec scale{};
    for (std::size_t i = 0; i < kParameters; ++i) scale[i] = std::sqrt(std::max(ev.jtj[i][i], 1e-300));
    bool accepted = false;
    while (!accepted) {
      const auto solve = [&](bool hold_tau, Vec& step) {
        MatP a{};
        Vec b{};
        for (std::size_t i = 0; i < kParameters; ++i) {
          b[i] = ev.jtr[i] / scale[i];
          for (std::size_t j = 0; j < kParameters; ++j) a[i][j] = ev.jtj[i][j] / (scale[i] * scale[j]);
          a[i][i] += lambda;
        }
        if (hold_tau) hold(a, b, coil_tau);
        step = b;
        if (!cholesky_solve(a, step)) return false;
        for (std::size_t i = 0; i < kParameters; ++i) step[i] /= scale[i];
        return true;
      };
      Vec step{};
      bool usable = solve(!fit_tau, step);
      if (usable && fit_tau && theta[coil_tau] == 0.0 && step[coil_tau] < 0.0) usable = solve(true, step);
      Vec next = theta;
      double moved = 0.0;  // |J dtheta|^2, to first order
      if (usable) {
        for (std::size_t i = 0; i < kParameters; ++i) next[i] += step[i];
        next[coil_tau] = std::max(0.0, next[coil_tau]);
        for (std::size_t i = 0; i < kParameters; ++i)
          for (std::size_t j = 0; j < kParameters; ++j)
            moved += (next[i] - theta[i]) * ev.jtj[i][j] * (next[j] - theta[j]);
        usable = next[omega] > 0.0 && next[omega] < max_w && std::isfinite(next[zeta]) && next[zeta] > -1.0 &&
                 next[zeta] < 100.0 && std::isfinite(next[coil_tau]) && next[coil_tau] * next[omega] <= 1.0;
      }
      const double rss = usable ? evaluate(d, next, false).rss : std::numeric_limits<double>::quiet_NaN();
      if (std::isfinite(rss) && rss <= ev.rss) {
        const bool small = moved <= 1e-8 * ev.rss / dof || rss == ev.rss;
        theta = next;
        ev = evaluate(d, theta, true);
        lambda = std::max(lambda / 10.0, 1e-12);
        accepted = true;
        if (small) {
          out.converged = true;
          out.theta = theta;
          out.ev = ev;
          return out;
        }
      } else {
        lambda *= 10.0;
        if (lambda > 1e12) {
          // No step lowers the residual: a minimum to the rounding of the sums.
          out.converged = true;
          out.theta = theta;
          out.ev = ev;
          return out;
        }
      }
    }
  }
  out.theta = theta;
  out.ev = ev;
  out.why = "no convergence in " + std::to_string(options.max_iterations) + " Levenberg-Marquardt iterations";
  return out;
}

}  // namespace

double t975(double dof) {
  // Cornish-Fisher expansion about the normal quantile (Abramowitz & Stegun 26.7.5): within 1e-5
  // of the exact quantile for dof >= 10 (the fit has dof >= 46).
  const double z = 1.959963984540054;
  const double z2 = z * z;
  const double g1 = (z2 + 1.0) * z / 4.0;
  const double g2 = ((5.0 * z2 + 16.0) * z2 + 3.0) * z / 96.0;
  const double g3 = (((3.0 * z2 + 19.0) * z2 + 17.0) * z2 - 15.0) * z / 384.0;
  const double g4 = ((((79.0 * z2 + 776.0) * z2 + 1482.0) * z2 - 1920.0) * z2 - 945.0) * z / 92160.0;
  const double v = dof;
  return z + g1 / v + g2 / (v * v) + g3 / (v * v * v) + g4 / (v * v * v * v);
}

std::vector<double> simulate(double omega_rad_s, double zeta_, double gain_m_per_duty, double offset_m,
                             double h_s, double duty_before, const std::vector<double>& duty, std::size_t n,
                             double coil_tau_s) {
  std::vector<double> out(n);
  const Step3 st = discretise3(omega_rad_s, zeta_, gain_m_per_duty, coil_tau_s, h_s, false).step;
  std::array<double, 3> s{gain_m_per_duty * duty_before, 0.0, duty_before};
  for (std::size_t k = 0; k < n; ++k) {
    out[k] = offset_m + s[0];
    if (k + 1 == n) break;
    const double u = duty[k];
    std::array<double, 3> next{};
    for (std::size_t i = 0; i < 3; ++i)
      next[i] = st.a[i][0] * s[0] + st.a[i][1] * s[1] + st.a[i][2] * s[2] + st.b[i] * u;
    s = next;
  }
  return out;
}

std::string check(const Recording& r, const Options& options) {
  // The fit needs more samples than parameters for its noise estimate, whatever the options say.
  return detail::check_series(r.t_s, r.duty, r.duty_before, r.x_m, "x_m", r.first_line,
                              std::max(options.min_samples, kParameters + 2), options.time_tolerance);
}

Result identify(const Recording& recording, const Options& options) {
  Result result;
  if (std::string bad = check(recording, options); !bad.empty()) {
    result.failure = Failure::bad_input;
    result.error = bad;
    return result;
  }
  const std::size_t n = recording.t_s.size();
  const double h = (recording.t_s[n - 1] - recording.t_s[0]) / static_cast<double>(n - 1);
  const double x_mean =
      std::accumulate(recording.x_m.begin(), recording.x_m.end(), 0.0) / static_cast<double>(n);
  const Data d{recording.x_m, recording.duty, recording.duty_before, h, n, x_mean};
  const auto fail = [&](std::string why) {
    result.failure = Failure::no_fit;
    result.error = std::move(why);
    return result;
  };

  // The starts: ARX on every 1st, 2nd, 4th, ... sample (the fewer the samples per period, the
  // less the sensor noise biases its poles), then a grid over the firmware's range.
  struct Start {
    Concentrated c;
    std::string name;
    std::size_t decimation = 0;
  };
  std::vector<Start> starts;
  const double max_w = 3.0 / h;
  for (std::size_t dec = 1; n / dec >= 50; dec *= 2) {
    const auto poles = arx(d, dec);
    if (!poles || !(poles->first < max_w) || poles->second > 10.0) continue;
    if (const auto c = concentrate(d, poles->first, poles->second)) {
      starts.push_back({*c, "ARX on every " + ordinal(dec) + "sample", dec});
    }
  }
  const auto best_arx = std::min_element(starts.begin(), starts.end(),
                                         [](const Start& a, const Start& b) { return a.c.rss < b.c.rss; });
  if (best_arx != starts.end()) {
    result.fit.arx_omega_rad_s = best_arx->c.theta[omega];
    result.fit.arx_zeta = best_arx->c.theta[zeta];
    result.fit.arx_decimation = best_arx->decimation;
  }
  constexpr int kGridOmegas = 31;
  const double w_lo = options.omega_min_rad_s, w_hi = std::min(options.omega_max_rad_s, max_w / 2.0);
  for (int i = 0; i < kGridOmegas && w_hi > w_lo; ++i) {
    const double w = w_lo * std::pow(w_hi / w_lo, i / (kGridOmegas - 1.0));
    for (const double z : {0.02, 0.1, 0.3, 0.6, 1.0, 1.4}) {
      if (const auto c = concentrate(d, w, z)) starts.push_back({*c, "grid", 0});
    }
  }
  if (starts.empty()) return fail("no start for the fit: the response does not determine a gain");
  std::stable_sort(starts.begin(), starts.end(),
                   [](const Start& a, const Start& b) { return a.c.rss < b.c.rss; });

  // Refine the best three distinct starts; the lowest residual wins.
  std::vector<const Start*> chosen;
  for (const Start& s : starts) {
    const bool near = std::any_of(chosen.begin(), chosen.end(), [&](const Start* c) {
      return std::fabs(c->c.theta[omega] / s.c.theta[omega] - 1.0) < 0.05 &&
             std::fabs(c->c.theta[zeta] - s.c.theta[zeta]) < 0.05;
    });
    if (!near) chosen.push_back(&s);
    if (chosen.size() == 3) break;
  }
  std::optional<Refined> best;
  std::string best_start, why_not;
  for (const Start* s : chosen) {
    Refined r = refine(d, s->c.theta, options, false);
    if (!r.converged) {
      if (why_not.empty()) why_not = r.why;
      continue;
    }
    if (!best || r.ev.rss < best->ev.rss) {
      best = r;
      best_start = s->name;
    }
  }
  if (!best) return fail("the fit did not converge: " + why_not);
  Fit& fit = result.fit;

  // The coil's lag: refined from the second-order fit with tau free, from tau = 0 (the bound's
  // active set lets the data pull it up, or leaves it there). Kept when the F-test of the one
  // extra parameter rejects tau = 0 at 5 %: F = (RSS_2 - RSS_3) / (RSS_3 / (n - 5)) above
  // F(0.95; 1, n - 5) = t(0.975, n - 5)^2 (one-sided in effect: tau < 0 is not a lag, so an
  // ideal plant's recording keeps the lag in about 2.5 % of noise draws, with tau near 0).
  fit.second_order_rms_residual_m = std::sqrt(best->ev.rss / static_cast<double>(n));
  if (options.fit_coil_lag) {
    Refined r = refine(d, best->theta, options, true);
    if (r.converged && r.theta[coil_tau] > 0.0 && r.ev.rss < best->ev.rss) {
      const double dof_lag = static_cast<double>(n - kParameters);
      fit.coil_lag_f = r.ev.rss > 0.0 ? (best->ev.rss - r.ev.rss) / (r.ev.rss / dof_lag)
                                      : std::numeric_limits<double>::infinity();
      fit.coil_lag_f_limit = t975(dof_lag) * t975(dof_lag);
      fit.coil_lag_tested_s = r.theta[coil_tau];
      if (fit.coil_lag_f > fit.coil_lag_f_limit) {
        best = r;
        fit.coil_lag = true;
      }
    }
  }
  const std::size_t parameters = fit.coil_lag ? kParameters : kParameters - 1;

  // The standard errors: cov = s^2 (J^T J)^-1 over the fitted parameters, inverted in the scaled
  // coordinates (tau's row and column held out when the lag is not kept).
  const double dof = static_cast<double>(n - parameters);
  const double s2 = best->ev.rss / dof;
  Vec scale{};
  for (std::size_t i = 0; i < kParameters; ++i) scale[i] = std::sqrt(best->ev.jtj[i][i]);
  if (!fit.coil_lag) scale[coil_tau] = 1.0;
  MatP a{};
  Vec unused{};
  for (std::size_t i = 0; i < kParameters; ++i)
    for (std::size_t j = 0; j < kParameters; ++j) a[i][j] = best->ev.jtj[i][j] / (scale[i] * scale[j]);
  if (!fit.coil_lag) hold(a, unused, coil_tau);
  MatP inverse{};
  for (std::size_t c = 0; c < kParameters; ++c) {
    Vec e{};
    e[c] = 1.0;
    if (!(scale[c] > 0.0) || !cholesky_solve(a, e))
      return fail("the recording does not determine the parameters (J^T J is singular at the fit)");
    for (std::size_t i = 0; i < kParameters; ++i) inverse[i][c] = e[i] / (scale[i] * scale[c]);
  }
  if (!fit.coil_lag) inverse[coil_tau][coil_tau] = 0.0;
  fit.parameters = parameters;
  fit.samples = n;
  fit.sample_interval_s = h;
  fit.t_quantile = t975(dof);
  fit.iterations = best->iterations;
  fit.start = best_start;
  Estimate* estimates[kParameters] = {&fit.omega_rad_s, &fit.zeta, &fit.gain_m_per_duty, &fit.offset_m,
                                      &fit.coil_tau_s};
  std::vector<double> residuals;
  std::vector<Vec> rows;
  // The Jacobian's rows only for the dead band's share; the residuals always.
  const bool banded = options.dead_band_m > 0.0;
  evaluate(d, best->theta, banded, &residuals, banded ? &rows : nullptr);
  // The dead band's share (Options::dead_band_m): the estimate moves by (J^T J)^-1 J^T dx for a
  // small displacement dx of the samples; stiction leaves the coil anywhere within +-B of where
  // the model rests it, so each stretch of constant duty may carry its own offset b_j, |b_j| <= B.
  // The worst case over them is B sum_j |sum_{k in stretch j} c_k| for the row c of
  // (J^T J)^-1 J^T. Sample k's stretch is that of the duty it ends (sample 0: the duty before).
  std::array<double, kParameters> systematic{};
  if (banded) {
    Vec run_sum{};
    const auto close_stretch = [&] {
      for (std::size_t i = 0; i < kParameters; ++i) systematic[i] += std::fabs(run_sum[i]);
      run_sum = Vec{};
    };
    for (std::size_t k = 0; k < n; ++k) {
      if (k >= 2 && recording.duty[k - 1] != recording.duty[k - 2]) close_stretch();
      if (k == 1 && recording.duty[0] != recording.duty_before) close_stretch();
      for (std::size_t i = 0; i < kParameters; ++i)
        for (std::size_t j = 0; j < kParameters; ++j) run_sum[i] += inverse[i][j] * rows[k][j];
    }
    close_stretch();
    for (double& v : systematic) v *= options.dead_band_m;
  }
  for (std::size_t i = 0; i < kParameters; ++i) {
    Estimate& e = *estimates[i];
    e.value = best->theta[i];
    e.std_error = std::sqrt(std::max(0.0, s2 * inverse[i][i]));
    e.systematic = systematic[i];
    e.low = e.value - fit.t_quantile * e.std_error - e.systematic;
    e.high = e.value + fit.t_quantile * e.std_error + e.systematic;
    for (std::size_t j = 0; j < kParameters; ++j) {
      const double norm = std::sqrt(inverse[i][i] * inverse[j][j]);
      fit.correlation[i][j] = norm > 0.0 ? inverse[i][j] / norm : 0.0;
    }
  }
  double lag = 0.0, sum2 = 0.0;
  for (std::size_t k = 0; k < n; ++k) {
    sum2 += residuals[k] * residuals[k];
    if (k + 1 < n) lag += residuals[k] * residuals[k + 1];
  }
  fit.residual_lag1 = sum2 > 0.0 ? lag / sum2 : 0.0;
  fit.rms_residual_m = std::sqrt(best->ev.rss / static_cast<double>(n));
  fit.sigma_m = std::sqrt(s2);
  double spread = 0.0;
  for (double x : recording.x_m) spread += (x - x_mean) * (x - x_mean);
  fit.fit_pct = spread > 0.0 ? 100.0 * (1.0 - std::sqrt(best->ev.rss / spread)) : 0.0;

  // The firmware's range, and a gain the drive can use.
  const double w = fit.omega_rad_s.value, z = fit.zeta.value, g = fit.gain_m_per_duty.value;
  if (!(w >= options.omega_min_rad_s && w <= options.omega_max_rad_s))
    return fail("the fit's natural frequency " + fmt(w) + " rad/s is outside the firmware's " +
                fmt(options.omega_min_rad_s) + ".." + fmt(options.omega_max_rad_s) + " rad/s");
  if (!(z >= options.zeta_min && z <= options.zeta_max))
    return fail("the fit's damping ratio " + fmt(z) + " is outside the firmware's " + fmt(options.zeta_min) +
                ".." + fmt(options.zeta_max));
  if (!(g > 0.0))
    return fail("the fit's gain " + fmt(g) +
                " m per duty is not positive: the sensor's axis is opposite to the drive's (negate x_m)");
  return result;
}

}  // namespace ldm::identify
