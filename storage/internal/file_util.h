#ifndef PANOLOC_STORAGE_INTERNAL_FILE_UTIL_H_
#define PANOLOC_STORAGE_INTERNAL_FILE_UTIL_H_

#include <cstddef>
#include <functional>
#include <string>
#include <string_view>

#include "storage/status.h"

namespace panoloc::storage::internal {

// Writes `data` to `path` atomically: to a temporary file in the same directory (mode 0644),
// fsync, rename over `path`, fsync the directory. Readers see the old file or the new one,
// never a part. `before_rename`, when set, runs after the temporary file is complete and before
// the rename (a test hook); a non-OK result aborts the write and removes the temporary file.
Status WriteFileAtomically(const std::string& path, std::string_view data,
                           const std::function<Status()>& before_rename = {});

// Reads a whole file. kNotFound when it does not exist, kFailedPrecondition when it is larger
// than `max_bytes` or not a regular file, kInternal on other I/O errors.
StatusOr<std::string> ReadFileToString(const std::string& path, size_t max_bytes);

}  // namespace panoloc::storage::internal

#endif  // PANOLOC_STORAGE_INTERNAL_FILE_UTIL_H_
