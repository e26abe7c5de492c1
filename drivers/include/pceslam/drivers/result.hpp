#pragma once
/// A value or the reason there is none; the decoders' return type.
#include <utility>
#include <variant>

#include "pceslam/drivers/counters.hpp"

namespace pceslam::drivers {

template <class T>
class Result {
 public:
  Result(T value) : v_(std::move(value)) {}           // NOLINT(google-explicit-constructor)
  Result(DropReason reason) : v_(reason) {}           // NOLINT(google-explicit-constructor)
  [[nodiscard]] bool ok() const noexcept { return std::holds_alternative<T>(v_); }
  explicit operator bool() const noexcept { return ok(); }
  [[nodiscard]] const T& value() const& { return std::get<T>(v_); }
  [[nodiscard]] T& value() & { return std::get<T>(v_); }
  [[nodiscard]] T&& value() && { return std::get<T>(std::move(v_)); }
  [[nodiscard]] const T* operator->() const { return &std::get<T>(v_); }
  [[nodiscard]] const T& operator*() const& { return std::get<T>(v_); }
  [[nodiscard]] DropReason error() const { return std::get<DropReason>(v_); }

 private:
  std::variant<T, DropReason> v_;
};

}  // namespace pceslam::drivers
