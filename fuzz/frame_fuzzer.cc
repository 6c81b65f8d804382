// Fuzz target: the bytes a client sends, as the daemon reads them. Frames are cut by the
// decoder (under the pre-handshake cap first, the normal cap after a Hello), parsed as
// Envelopes, range-checked as the daemon does in front of the engine, and the request bodies
// that carry files or names go through the storage checks behind it (spot file decoding, name
// validation).

#include <google/protobuf/stubs/logging.h>

#include <cstddef>
#include <cstdint>
#include <string>

#include "daemon/request_checks.h"
#include "proto/api.pb.h"
#include "proto/framing.h"
#include "storage/records.h"
#include "storage/spot_file.h"

namespace {

void HandleRequest(const panoloc::proto::Request& request) {
  (void)panoloc::daemon::CheckRequest(request);
  switch (request.body_case()) {
    case panoloc::proto::Request::kImportSpot:
      (void)panoloc::storage::DecodeSpotFile(request.import_spot().file(), "upload");
      (void)panoloc::storage::ValidateName(request.import_spot().name(), "name");
      break;
    case panoloc::proto::Request::kRenameSpot:
      (void)panoloc::storage::ValidateName(request.rename_spot().new_name(), "new name");
      break;
    case panoloc::proto::Request::kStartGoal:
      (void)panoloc::storage::ValidateName(request.start_goal().learn_spot().name(), "name");
      break;
    default:
      break;
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  // protobuf's line about every string that is not UTF-8 (the daemon rate-limits them).
  static const bool quiet = (google::protobuf::SetLogHandler(nullptr), true);
  (void)quiet;
  panoloc::wire::FrameDecoder decoder(4096);
  size_t pos = 0;
  while (pos < size) {
    size_t used = 0;
    const auto result = decoder.Feed(data + pos, size - pos, &used);
    pos += used;
    if (result != panoloc::wire::FrameDecoder::Result::kFrame) break;
    panoloc::proto::Envelope env;
    if (!env.ParseFromString(decoder.payload()) || !env.has_request()) continue;
    if (env.request().has_hello()) decoder.set_max_frame_bytes(panoloc::wire::kMaxFrameBytes);
    HandleRequest(env.request());
  }
  return 0;
}
