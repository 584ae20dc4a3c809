// The verdict of one glp_simplex call on a feasibility LP, shared by minimax.cpp and staged.cpp
// (internal to host/robust).
#pragma once

#include <glpk.h>

#include <optional>
#include <string>

namespace ldm::robust::detail {

// True: a feasible (or optimal) solution; false: GLPK proved the LP infeasible (by the simplex or
// by the presolver); nullopt with *error set: the solver failed.
inline std::optional<bool> simplex_verdict(glp_prob* lp, int ret, std::string* error) {
  if (ret == GLP_ENOPFS || ret == GLP_ENODFS) return false;  // the presolver's infeasible verdict
  if (ret != 0) {
    *error = "glp_simplex failed with code " + std::to_string(ret);
    return std::nullopt;
  }
  const int status = glp_get_status(lp);
  if (status == GLP_NOFEAS || status == GLP_INFEAS) return false;
  if (status != GLP_OPT && status != GLP_FEAS) {
    *error = "glp_simplex ended with status " + std::to_string(status);
    return std::nullopt;
  }
  return true;
}

}  // namespace ldm::robust::detail
