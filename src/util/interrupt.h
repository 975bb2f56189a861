#pragma once
// SIGTERM and SIGINT as a request to stop at the next safe point. Slurm ends a job at its time limit (and on
// preemption) with SIGTERM and kills it some seconds later: the handler only records the signal (it is
// async-signal-safe: one store to a volatile sig_atomic_t), the tile job's stage loops check the flag at each
// step boundary, write a checkpoint and return, and the command exits with kExitInterrupted so that a batch
// script can requeue the job (docs/reliability.md, cluster/slurm/satsplat-run.sbatch).

#include <string>

#include "util/error.h"

namespace satsplat {

// Exit status of a command stopped by SIGTERM or SIGINT after writing its checkpoint: 75, sysexits.h's
// EX_TEMPFAIL ("try again later"). Rerunning the same command (`run --resume`) continues the work.
inline constexpr int kExitInterrupted = 75;

// Installs the handlers of SIGTERM and SIGINT (idempotent). Each handler is reset to the default action after it
// fires once (SA_RESETHAND), so that a second Ctrl-C ends the process at once.
void InstallInterruptHandlers();
// Whether SIGTERM or SIGINT arrived since the handlers were installed (or since ClearInterrupt).
bool InterruptRequested();
// The signal that arrived (SIGTERM, SIGINT), 0 when none.
int InterruptSignal();
// "SIGTERM", "SIGINT", or "signal N".
std::string InterruptSignalName();
// Forgets an arrived signal and reinstalls the handlers (tests that interrupt a job and resume it in one process).
void ClearInterrupt();

// Thrown by a command whose job stopped on an interrupt after saving its state; main prints the message and
// exits with kExitInterrupted.
class Interrupted : public Error {
 public:
  explicit Interrupted(const std::string& message) : Error(message) {}
};

}  // namespace satsplat
