// Cooperative cancellation: Ctrl-C (SIGINT) and SIGTERM during a C++ call set a flag that
// the long loops poll, so a render ends promptly (Python's own handlers cannot run while
// C++ holds the thread without the GIL).
#pragma once
#include <atomic>

namespace hybridvr {

/// The signal that asked to stop (0: none; kCancelRequested: request_cancel()).
std::atomic<int>& cancel_signal();

/// The value request_cancel() leaves in cancel_signal() (no signal has a negative number).
constexpr int kCancelRequested = -1;

/// Asks the core call in progress (or the next one) to stop, from any thread: an
/// interactive viewer cancels a render that a newer event made stale. Unlike a signal,
/// a request survives the start of the next CancelScope, until clear_cancel_request().
inline void request_cancel() { cancel_signal().store(kCancelRequested); }

/// Withdraws a request_cancel() that no core call has seen (a signal stays).
inline void clear_cancel_request() {
  int expected = kCancelRequested;
  cancel_signal().compare_exchange_strong(expected, 0);
}

inline bool cancel_requested() { return cancel_signal().load(std::memory_order_relaxed) != 0; }

/// Installs the flag-setting handlers for SIGINT and SIGTERM for its lifetime and puts
/// the previous handlers back afterwards. It clears a signal left from before, not a
/// request_cancel() (that may come between two core calls of one render).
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
