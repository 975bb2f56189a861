#pragma once
// Command-line values shared by the commands: comma-separated numbers (--aoi E0,N0,E1,N1, --heights LO,HI).

#include <stdexcept>
#include <string>
#include <vector>

#include "util/error.h"

namespace satsplat::cli {

// Exactly `count` comma-separated numbers, or Error naming the option and the part that is not a number.
inline std::vector<double> ParseNumbers(const std::string& text, std::size_t count, const std::string& option) {
  std::vector<double> v;
  std::size_t pos = 0;
  while (pos <= text.size()) {
    const std::size_t comma = text.find(',', pos);
    const std::string part = text.substr(pos, comma == std::string::npos ? std::string::npos : comma - pos);
    try {
      std::size_t used = 0;
      v.push_back(std::stod(part, &used));
      if (used != part.size()) throw std::invalid_argument(part);
    } catch (const std::exception&) {
      Fail("{} '{}': '{}' is not a number", option, text, part);
    }
    if (comma == std::string::npos) break;
    pos = comma + 1;
  }
  if (v.size() != count) Fail("{} '{}' needs {} comma-separated numbers", option, text, count);
  return v;
}

}  // namespace satsplat::cli
