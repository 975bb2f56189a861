#include "util/time.h"

#include <fmt/format.h>

#include <cmath>
#include <cstdio>

namespace satsplat {
namespace {

// Days since 1970-01-01 of a proleptic Gregorian date (H. Hinnant's algorithm).
long DaysFromCivil(int y, int m, int d) {
  y -= m <= 2;
  const long era = (y >= 0 ? y : y - 399) / 400;
  const long yoe = y - era * 400;
  const long doy = (153 * (m + (m > 2 ? -3 : 9)) + 2) / 5 + d - 1;
  const long doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
  return era * 146097 + doe - 719468;
}

int DaysInMonth(int y, int m) {
  static const int kDays[12] = {31, 28, 31, 30, 31, 30, 31, 31, 30, 31, 30, 31};
  const bool leap = (y % 4 == 0 && y % 100 != 0) || y % 400 == 0;
  return m == 2 && leap ? 29 : kDays[m - 1];
}

bool Valid(const UtcTime& t) {
  return t.month >= 1 && t.month <= 12 && t.day >= 1 && t.day <= DaysInMonth(t.year, t.month) && t.hour >= 0 &&
         t.hour < 24 && t.minute >= 0 && t.minute < 60 && t.second >= 0 && t.second < 61;
}

}  // namespace

std::string UtcTime::Iso8601() const {
  const double whole = std::floor(second);
  if (second - whole > 1e-9) {
    return fmt::format("{:04d}-{:02d}-{:02d}T{:02d}:{:02d}:{:09.6f}Z", year, month, day, hour, minute, second);
  }
  return fmt::format("{:04d}-{:02d}-{:02d}T{:02d}:{:02d}:{:02d}Z", year, month, day, hour, minute, int(whole));
}

double UtcTime::PosixSeconds() const {
  return double(DaysFromCivil(year, month, day)) * 86400.0 + hour * 3600.0 + minute * 60.0 + second;
}

UtcTime UtcTime::FromPosixSeconds(double seconds) {
  const double days_f = std::floor(seconds / 86400.0);
  long z = static_cast<long>(days_f) + 719468;
  const long era = (z >= 0 ? z : z - 146096) / 146097;
  const long doe = z - era * 146097;
  const long yoe = (doe - doe / 1460 + doe / 36524 - doe / 146096) / 365;
  const long doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
  const long mp = (5 * doy + 2) / 153;
  UtcTime t;
  t.day = static_cast<int>(doy - (153 * mp + 2) / 5 + 1);
  t.month = static_cast<int>(mp < 10 ? mp + 3 : mp - 9);
  t.year = static_cast<int>(yoe + era * 400 + (t.month <= 2));
  double rest = seconds - days_f * 86400.0;
  t.hour = static_cast<int>(rest / 3600.0);
  rest -= t.hour * 3600.0;
  t.minute = static_cast<int>(rest / 60.0);
  t.second = rest - t.minute * 60.0;
  return t;
}

std::optional<UtcTime> ParseUtcTime(const std::string& text) {
  UtcTime t;
  int consumed = 0;
  if (text.size() == 14 && text.find_first_not_of("0123456789") == std::string::npos) {
    int sec = 0;
    if (std::sscanf(text.c_str(), "%4d%2d%2d%2d%2d%2d", &t.year, &t.month, &t.day, &t.hour, &t.minute, &sec) !=
        6) {
      return std::nullopt;
    }
    t.second = sec;
  } else if (std::sscanf(text.c_str(), "%4d-%2d-%2dT%2d:%2d:%lf%n", &t.year, &t.month, &t.day, &t.hour, &t.minute,
                         &t.second, &consumed) == 6 ||
             std::sscanf(text.c_str(), "%4d:%2d:%2d %2d:%2d:%lf%n", &t.year, &t.month, &t.day, &t.hour, &t.minute,
                         &t.second, &consumed) == 6 ||
             std::sscanf(text.c_str(), "%4d-%2d-%2d %2d:%2d:%lf%n", &t.year, &t.month, &t.day, &t.hour, &t.minute,
                         &t.second, &consumed) == 6) {
    const std::string rest = text.substr(static_cast<std::size_t>(consumed));
    if (!(rest.empty() || rest == "Z" || rest == "+00:00")) return std::nullopt;
  } else {
    return std::nullopt;
  }
  if (!Valid(t)) return std::nullopt;
  return t;
}

}  // namespace satsplat
