#pragma once
// The in-tree worker's loop (`satsplat worker`, docs/formats.md, "The worker protocol"): prints the handshake of
// a backend (backends.h), then reads one request per line and answers each on one line, in order, until a
// `shutdown` request or the end of its input. A request that fails (an unreadable input, an op the backend
// lacks) gets an `ok: false` reply and the loop goes on; only the output stream failing ends it early.
// Outputs are written atomically (temporary name, then rename) at the request's output path.

#include <iosfwd>

#include "worker/backends.h"

namespace satsplat::worker {

// The backend's handshake.
Handshake HandshakeOf(const Backend& backend);

// Answers one request (not shutdown): reads the input, runs the backend, resamples to the requested size,
// writes the output. Never throws: failures become ok = false replies.
Reply Answer(Backend& backend, const Request& request);

// The loop; returns the process exit status (0, or 1 when the output stream failed). `out` must be the only
// writer of the process's stdout: the loop logs through spdlog's default logger, which must write to stderr
// (SetupLogging in src/util/logging.h; spdlog's own default writes to stdout).
int Serve(Backend& backend, std::istream& in, std::ostream& out);

}  // namespace satsplat::worker
