#pragma once
// The Sat-NeRF / EOGS per-image JSON and the rpcm RPC dictionary inside it.

#include <filesystem>
#include <nlohmann/json_fwd.hpp>

#include "geo/rpc.h"
#include "io/dataset.h"

namespace satsplat::io {

// rpcm dict (row_offset ... col_den) <-> RpcModel. Throws Error naming the missing or non-numeric key.
geo::RpcModel RpcFromJson(const nlohmann::json& j);
nlohmann::json RpcToJson(const geo::RpcModel& rpc);

// Reads one JSON; throws FileError naming the path and the field. image_path is set when `img` exists beside it.
SatImage ReadSatNerfJson(const std::filesystem::path& path);
// Writes one JSON (atomically): img, width, height, sun angles as strings, acquisition_date YYYYMMDDhhmmss,
// geojson footprint and centre, min_alt, max_alt, rpc.
void WriteSatNerfJson(const std::filesystem::path& path, const SatImage& image);

}  // namespace satsplat::io
