#pragma once
// JSON files with errors that name the file and the field.
#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>

#include "dama/core/error.h"

namespace dama {

using Json = nlohmann::json;

// Parses a JSON file; a parse error names the file and the byte offset.
Json read_json(const std::filesystem::path& path);
// Writes pretty-printed JSON atomically.
void write_json(const std::filesystem::path& path, const Json& value);

// j[key] converted to T; throws dama::Error("<source>: <key>", ...) when missing or mistyped.
template <typename T>
T json_get(const Json& j, const std::string& key, const std::string& source) {
  if (!j.is_object() || !j.contains(key)) throw Error(source, "missing field '" + key + "'");
  try {
    return j.at(key).get<T>();
  } catch (const nlohmann::json::exception& e) {
    throw Error(source, "field '" + key + "' has the wrong type: " + e.what());
  }
}

// Like json_get, but returns `fallback` when the key is absent.
template <typename T>
T json_get_or(const Json& j, const std::string& key, const T& fallback, const std::string& source) {
  if (!j.is_object() || !j.contains(key)) return fallback;
  return json_get<T>(j, key, source);
}

}  // namespace dama
