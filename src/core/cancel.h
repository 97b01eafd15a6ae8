// Cooperative cancellation: Ctrl-C (SIGINT) and SIGTERM during a C++ call set a flag that
// the long loops poll, so a render ends promptly (Python's own handlers cannot run while
// C++ holds the thread without the GIL).
#pragma once
#include <atomic>

namespace hybridvr {

/// The signal that asked to stop (0: none).
std::atomic<int>& cancel_signal();

inline bool cancel_requested() { return cancel_signal().load(std::memory_order_relaxed) != 0; }

/// Installs the flag-setting handlers for SIGINT and SIGTERM for its lifetime and puts
/// the previous handlers back afterwards.
class CancelScope {
 public:
  CancelScope();
  ~CancelScope();
  CancelScope(const CancelScope&) = delete;
  CancelScope& operator=(const CancelScope&) = delete;
  /// The signal received inside the scope, or 0.
  int received() const { return cancel_signal().load(); }

 private:
  struct Saved;
  Saved* saved_;
};

}  // namespace hybridvr
