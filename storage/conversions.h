#ifndef PANOLOC_STORAGE_CONVERSIONS_H_
#define PANOLOC_STORAGE_CONVERSIONS_H_

// Conversions between the stored records and their protobuf form (proto/store.proto).
//
// ToProto never fails: it writes the current format version. FromProto checks everything a
// file or a database row could get wrong (format version, sizes, ranges, finiteness) and returns
// kInvalidArgument with a message naming the field, or kFailedPrecondition when the format
// version is newer than this panoloc knows; it never aborts on bad input. On error `*out` is
// left unspecified.

#include <cstdint>

#include "core/panorama_model.h"
#include "proto/store.pb.h"
#include "storage/records.h"
#include "storage/status.h"

namespace panoloc::storage {

// Current format versions of the stored messages; a reader accepts 1..current.
inline constexpr uint32_t kPanoramaModelFormatVersion = 1;
inline constexpr uint32_t kColorTableFormatVersion = 1;
inline constexpr uint32_t kSpotFormatVersion = 1;
inline constexpr uint32_t kTargetFormatVersion = 1;

proto::StoredPanoramaModel ToProto(const core::PanoramaModel& model);
Status FromProto(const proto::StoredPanoramaModel& stored, core::PanoramaModel* out);

proto::CameraSetting ToProto(const CameraSetting& setting);
Status FromProto(const proto::CameraSetting& stored, CameraSetting* out);

// Precondition: calibration.table is not empty (checked by Validate, see below).
proto::StoredColorTable ToProto(const Calibration& calibration);
Status FromProto(const proto::StoredColorTable& stored, Calibration* out);

proto::StoredSpot ToProto(const Spot& spot);
Status FromProto(const proto::StoredSpot& stored, Spot* out);

// Confidences are written sorted by spot name.
proto::StoredTarget ToProto(const Target& target);
// `out->confidences` comes back sorted by spot name.
Status FromProto(const proto::StoredTarget& stored, Target* out);

// Checks a record before it is stored, with the same rules FromProto applies on the way back,
// so that whatever the store accepts it can read again. kInvalidArgument naming the field.
Status Validate(const Calibration& calibration);
Status Validate(const Spot& spot);
Status Validate(const Target& target);

}  // namespace panoloc::storage

#endif  // PANOLOC_STORAGE_CONVERSIONS_H_
