#pragma once
// UTC timestamps as they appear in satellite metadata.

#include <optional>
#include <string>

namespace satsplat {

struct UtcTime {
  int year = 2000, month = 1, day = 1, hour = 0, minute = 0;
  double second = 0;

  // ISO 8601 UTC, "2014-10-05T16:01:38Z" (fractional seconds written when present).
  std::string Iso8601() const;
  // Seconds since 1970-01-01T00:00:00Z, ignoring leap seconds (POSIX time).
  double PosixSeconds() const;
  static UtcTime FromPosixSeconds(double seconds);
};

// Parses "YYYYMMDDhhmmss" (Sat-NeRF acquisition_date), ISO 8601 "YYYY-MM-DDThh:mm:ss[.fff][Z]", the TIFF
// "YYYY:MM:DD hh:mm:ss" and GDAL's IMAGERY "YYYY-MM-DD hh:mm:ss", each as UTC. Returns nullopt when the text is
// none of these or names an impossible date.
std::optional<UtcTime> ParseUtcTime(const std::string& text);

}  // namespace satsplat
