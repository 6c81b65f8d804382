#ifndef PANOLOC_TESTS_TEST_SUPPORT_H_
#define PANOLOC_TESTS_TEST_SUPPORT_H_

// Helpers shared by the tests that run the real programs (panolocd, panoloc, panoloc-simbot):
// running a command line, reading a file, a fresh temporary directory, a figure in a program's
// output.

#include <cstddef>
#include <string>

namespace panoloc::tests {

struct RunResult {
  int exit_code = -1;  // -1: the command could not run or did not exit normally
  std::string output;  // stdout and stderr, interleaved
};

// Runs `command` through the shell and waits for it, capturing stdout and stderr.
RunResult RunCommand(const std::string& command);

// The whole file; empty when it cannot be read.
std::string ReadFile(const std::string& path);

// A new directory under the system's temporary directory, named after `tag`; the test fails
// (and "" is returned) when it cannot be made.
std::string MakeTempDir(const std::string& tag);

// The number right after the first `key` in `output` at or after `from`; NaN when there is none.
double NumberAfter(const std::string& output, const std::string& key, size_t from = 0);

}  // namespace panoloc::tests

#endif  // PANOLOC_TESTS_TEST_SUPPORT_H_
