#ifndef PANOLOC_STORAGE_INTERNAL_STATUS_MACROS_H_
#define PANOLOC_STORAGE_INTERNAL_STATUS_MACROS_H_

#include "storage/status.h"

// For storage's .cc files only: returns the Status of `expr` when it is not OK.
#define PANOLOC_RETURN_IF_ERROR(expr)                    \
  do {                                                   \
    ::panoloc::storage::Status panoloc_status_ = (expr); \
    if (!panoloc_status_.ok()) return panoloc_status_;   \
  } while (false)

#endif  // PANOLOC_STORAGE_INTERNAL_STATUS_MACROS_H_
