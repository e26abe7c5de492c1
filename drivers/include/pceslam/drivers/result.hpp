#pragma once
/// A value or the reason there is none: the project's one way to return a recoverable error
/// (CONTRIBUTING.md "One way to fail"). The decoders' reason is a DropReason, counted per
/// datagram; elsewhere an Error says for people what was wrong and where.
#include <string>
#include <utility>
#include <variant>

#include "pceslam/drivers/counters.hpp"

namespace pceslam::drivers {

/// Why a recoverable operation failed: what was wrong and where ("tiles/3_4_v2.pcd: checksum
/// differs from the index").
struct Error {
  std::string what;
};

template <class T, class E = DropReason>
class Result {
 public:
  Result(T value) : v_(std::move(value)) {}           // NOLINT(google-explicit-constructor)
  Result(E reason) : v_(std::move(reason)) {}         // NOLINT(google-explicit-constructor)
  [[nodiscard]] bool ok() const noexcept { return std::holds_alternative<T>(v_); }
  explicit operator bool() const noexcept { return ok(); }
  [[nodiscard]] const T& value() const& { return std::get<T>(v_); }
  [[nodiscard]] T& value() & { return std::get<T>(v_); }
  [[nodiscard]] T&& value() && { return std::get<T>(std::move(v_)); }
  [[nodiscard]] const T* operator->() const { return &std::get<T>(v_); }
  [[nodiscard]] T* operator->() { return &std::get<T>(v_); }
  [[nodiscard]] const T& operator*() const& { return std::get<T>(v_); }
  [[nodiscard]] T& operator*() & { return std::get<T>(v_); }
  [[nodiscard]] const E& error() const& { return std::get<E>(v_); }
  [[nodiscard]] E error() && { return std::get<E>(std::move(v_)); }

 private:
  std::variant<T, E> v_;
};

}  // namespace pceslam::drivers
