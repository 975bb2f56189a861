#include "util/interrupt.h"

#include <fmt/format.h>
#include <signal.h>

#include <csignal>

namespace satsplat {
namespace {

volatile std::sig_atomic_t g_signal = 0;

extern "C" void RecordSignal(int signal) { g_signal = signal; }

void Install(int signal) {
  struct sigaction action = {};
  action.sa_handler = RecordSignal;
  sigemptyset(&action.sa_mask);
  action.sa_flags = SA_RESTART | SA_RESETHAND;
  ::sigaction(signal, &action, nullptr);
}

}  // namespace

void InstallInterruptHandlers() {
  Install(SIGTERM);
  Install(SIGINT);
}

bool InterruptRequested() { return g_signal != 0; }

int InterruptSignal() { return int(g_signal); }

std::string InterruptSignalName() {
  const int s = InterruptSignal();
  if (s == SIGTERM) return "SIGTERM";
  if (s == SIGINT) return "SIGINT";
  return fmt::format("signal {}", s);
}

void ClearInterrupt() {
  g_signal = 0;
  InstallInterruptHandlers();
}

}  // namespace satsplat
