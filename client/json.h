#ifndef PANOLOC_CLIENT_JSON_H_
#define PANOLOC_CLIENT_JSON_H_

// API messages as JSON for scripts and the web page: field names as in proto/api.proto, every
// scalar field present (0, false, "" included), enums by name, 64-bit integers as numbers (not
// the strings of protobuf's own JSON mapping), bytes as base64, unset sub-messages and unset
// oneof members left out.

#include <google/protobuf/message.h>

#include <nlohmann/json.hpp>
#include <string>

namespace panoloc::client {

nlohmann::json ToJson(const google::protobuf::Message& message);

// One JSON document on one line.
std::string ToJsonText(const google::protobuf::Message& message);

std::string Base64Encode(const std::string& bytes);

}  // namespace panoloc::client

#endif  // PANOLOC_CLIENT_JSON_H_
