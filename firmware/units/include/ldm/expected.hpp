// A value or an error code: how firmware functions fail (no exceptions, no heap).
#pragma once

#include <utility>

namespace ldm {

template <class T, class E>
class Expected {
 public:
  constexpr Expected(T value)
      : value_{std::move(value)}, error_{}, ok_{true} {}  // NOLINT: implicit by design
  static constexpr Expected failure(E error) { return Expected{error, 0}; }
  constexpr bool ok() const { return ok_; }
  constexpr explicit operator bool() const { return ok_; }
  constexpr const T& value() const { return value_; }
  constexpr T& value() { return value_; }
  constexpr const T* operator->() const { return &value_; }
  constexpr E error() const { return error_; }

 private:
  constexpr Expected(E error, int) : value_{}, error_{error}, ok_{false} {}
  T value_;
  E error_;
  bool ok_;
};

}  // namespace ldm
