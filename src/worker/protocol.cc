#include "worker/protocol.h"

#include <algorithm>
#include <array>
#include <nlohmann/json.hpp>

namespace satsplat::worker {
namespace {

using nlohmann::json;
// Messages are written with their fields in the documented order (docs/formats.md), read in any order.
using ordered_json = nlohmann::ordered_json;

constexpr std::array<std::pair<Op, std::string_view>, 4> kOpNames{
    {{Op::kRefine, "refine"}, {Op::kDepth, "depth"}, {Op::kEmbed, "embed"}, {Op::kShutdown, "shutdown"}}};

// How many characters of an offending line a message quotes.
constexpr std::size_t kQuotedLineChars = 120;

std::string Quote(const std::string& line) {
  if (line.size() <= kQuotedLineChars) return "'" + line + "'";
  return "'" + line.substr(0, kQuotedLineChars) + "...'";
}

json ParseObject(const std::string& line, const char* what) {
  json j = json::parse(line, nullptr, /*allow_exceptions=*/false);
  if (j.is_discarded()) throw ProtocolError(fmt::format("{} is not JSON: {}", what, Quote(line)));
  if (!j.is_object()) throw ProtocolError(fmt::format("{} is not a JSON object: {}", what, Quote(line)));
  return j;
}

template <typename T>
T Field(const json& j, const char* key, const char* what, const std::string& line) {
  const auto it = j.find(key);
  if (it == j.end()) throw ProtocolError(fmt::format("{} has no '{}': {}", what, key, Quote(line)));
  bool type_ok = false;
  if constexpr (std::is_same_v<T, std::string>) {
    type_ok = it->is_string();
  } else if constexpr (std::is_same_v<T, bool>) {
    type_ok = it->is_boolean();
  } else if constexpr (std::is_floating_point_v<T>) {
    type_ok = it->is_number();
  } else if constexpr (std::is_unsigned_v<T>) {
    type_ok = it->is_number_unsigned() || (it->is_number_integer() && it->template get<std::int64_t>() >= 0);
  } else {
    type_ok = it->is_number_integer();
  }
  if (!type_ok) throw ProtocolError(fmt::format("{} has a mistyped '{}': {}", what, key, Quote(line)));
  return it->template get<T>();
}

template <typename T>
T OptionalField(const json& j, const char* key, T fallback, const char* what, const std::string& line) {
  if (!j.contains(key) || j.at(key).is_null()) return fallback;
  return Field<T>(j, key, what, line);
}

}  // namespace

std::string_view OpName(Op op) {
  for (const auto& [o, name] : kOpNames)
    if (o == op) return name;
  return "?";
}

std::optional<Op> ParseOp(std::string_view name) {
  for (const auto& [o, n] : kOpNames)
    if (n == name) return o;
  return std::nullopt;
}

std::string_view DepthKindName(DepthKind kind) { return kind == DepthKind::kDepth ? "depth" : "disparity"; }

bool Handshake::Has(Op op) const {
  if (op == Op::kShutdown) return true;
  return std::find(capabilities.begin(), capabilities.end(), OpName(op)) != capabilities.end();
}

std::string ToLine(const Handshake& h) {
  return ordered_json{
      {"protocol", h.protocol}, {"version", h.version}, {"backend", h.backend}, {"capabilities", h.capabilities}}
      .dump();
}

std::string ToLine(const Request& r) {
  ordered_json j{{"id", r.id}, {"op", std::string(OpName(r.op))}};
  if (r.op != Op::kShutdown) {
    j["input"] = r.input;
    j["output"] = r.output;
  }
  if (r.op == Op::kRefine) {
    j["prompt"] = r.prompt;
    j["seed"] = r.seed;
    if (!r.view.empty()) {
      ordered_json view = ordered_json::parse(r.view, nullptr, /*allow_exceptions=*/false);
      if (!view.is_object()) throw ProtocolError("a refine request's view must be a JSON object: " + r.view);
      j["view"] = std::move(view);
    }
  }
  if (r.op == Op::kRefine || r.op == Op::kDepth) {
    j["width"] = r.width;
    j["height"] = r.height;
  }
  return j.dump();
}

std::string ToLine(const Reply& r) {
  ordered_json j{{"id", r.id ? ordered_json(*r.id) : ordered_json(nullptr)}, {"ok", r.ok}};
  if (r.ok) {
    if (!r.output.empty()) j["output"] = r.output;
    j["seconds"] = r.seconds;
    if (r.depth_kind) j["depth_kind"] = std::string(DepthKindName(*r.depth_kind));
  } else {
    j["error"] = r.error;
  }
  // Replacement of invalid UTF-8 (a path or an error message in another encoding) keeps the line valid JSON.
  return j.dump(-1, ' ', false, ordered_json::error_handler_t::replace);
}

Handshake ParseHandshake(const std::string& line) {
  constexpr const char* kWhat = "the worker's handshake";
  const json j = ParseObject(line, kWhat);
  Handshake h;
  h.protocol = Field<std::string>(j, "protocol", kWhat, line);
  h.version = Field<int>(j, "version", kWhat, line);
  h.backend = OptionalField<std::string>(j, "backend", "", kWhat, line);
  const auto caps = j.find("capabilities");
  if (caps == j.end() || !caps->is_array())
    throw ProtocolError(fmt::format("{} has no 'capabilities' list: {}", kWhat, Quote(line)));
  for (const json& c : *caps) {
    if (!c.is_string())
      throw ProtocolError(fmt::format("{} has a capability that is not a string: {}", kWhat, Quote(line)));
    h.capabilities.push_back(c.get<std::string>());
  }
  return h;
}

Request ParseRequest(const std::string& line) {
  constexpr const char* kWhat = "the request";
  const json j = ParseObject(line, kWhat);
  Request r;
  r.line = line;
  r.id = Field<std::int64_t>(j, "id", kWhat, line);
  const std::string op = Field<std::string>(j, "op", kWhat, line);
  const std::optional<Op> parsed = ParseOp(op);
  if (!parsed) throw ProtocolError(fmt::format("the request has an unknown op '{}'", op));
  r.op = *parsed;
  if (r.op == Op::kShutdown) return r;
  r.input = Field<std::string>(j, "input", kWhat, line);
  r.output = Field<std::string>(j, "output", kWhat, line);
  r.prompt = OptionalField<std::string>(j, "prompt", "", kWhat, line);
  r.seed = OptionalField<std::uint64_t>(j, "seed", 0, kWhat, line);
  r.width = OptionalField<int>(j, "width", 0, kWhat, line);
  r.height = OptionalField<int>(j, "height", 0, kWhat, line);
  if (r.width < 0 || r.height < 0)
    throw ProtocolError(fmt::format("the request asks for a negative size: {}", Quote(line)));
  return r;
}

Reply ParseReply(const std::string& line) {
  constexpr const char* kWhat = "the worker's reply";
  const json j = ParseObject(line, kWhat);
  Reply r;
  if (j.contains("id") && !j.at("id").is_null()) r.id = Field<std::int64_t>(j, "id", kWhat, line);
  r.ok = Field<bool>(j, "ok", kWhat, line);
  if (!r.ok) {
    r.error = OptionalField<std::string>(j, "error", "(no message)", kWhat, line);
    return r;
  }
  r.output = OptionalField<std::string>(j, "output", "", kWhat, line);
  r.seconds = OptionalField<double>(j, "seconds", 0.0, kWhat, line);
  const std::string kind = OptionalField<std::string>(j, "depth_kind", "", kWhat, line);
  if (kind == "depth") r.depth_kind = DepthKind::kDepth;
  if (kind == "disparity") r.depth_kind = DepthKind::kDisparity;
  if (!kind.empty() && !r.depth_kind)
    throw ProtocolError(fmt::format("{} has depth_kind '{}', expected 'depth' or 'disparity'", kWhat, kind));
  return r;
}

std::optional<std::int64_t> RequestIdOf(const std::string& line) {
  const json j = json::parse(line, nullptr, /*allow_exceptions=*/false);
  if (j.is_discarded() || !j.is_object()) return std::nullopt;
  const auto it = j.find("id");
  if (it == j.end() || !it->is_number_integer()) return std::nullopt;
  return it->get<std::int64_t>();
}

}  // namespace satsplat::worker
