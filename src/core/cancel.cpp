#include "cancel.h"

#include <csignal>

namespace hybridvr {

std::atomic<int>& cancel_signal() {
  static std::atomic<int> flag{0};
  return flag;
}

namespace {
extern "C" void set_cancel_flag(int signal_number) { cancel_signal().store(signal_number); }
}  // namespace

struct CancelScope::Saved {
  struct sigaction interrupt, terminate;
};

CancelScope::CancelScope() : saved_(new Saved) {
  int left = cancel_signal().load();
  while (left > 0 && !cancel_signal().compare_exchange_weak(left, 0)) {
  }
  struct sigaction action {};
  action.sa_handler = set_cancel_flag;
  sigemptyset(&action.sa_mask);
  sigaction(SIGINT, &action, &saved_->interrupt);
  sigaction(SIGTERM, &action, &saved_->terminate);
}

CancelScope::~CancelScope() {
  sigaction(SIGINT, &saved_->interrupt, nullptr);
  sigaction(SIGTERM, &saved_->terminate, nullptr);
  delete saved_;
}

}  // namespace hybridvr
