#pragma once
// Logging setup (spdlog). Library code logs through spdlog's default logger; the executable configures it once.

#include <string_view>

namespace satsplat {

enum class LogLevel { kDebug, kInfo, kWarn, kError };

// Parses "debug", "info", "warn", "error"; throws Error on anything else.
LogLevel ParseLogLevel(std::string_view text);

// Logs to stderr (so stdout stays clean for --json outputs), with a timestamp and the level.
void SetupLogging(LogLevel level);

}  // namespace satsplat
