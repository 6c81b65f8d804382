// A driver for the fuzz targets where libFuzzer is not available (GCC builds, CI): runs every
// input of the corpus directories given, then -runs=N inputs made by mutating them (bit flips,
// byte changes, insertions, deletions, repeated and spliced chunks) from a fixed -seed=S, so
// that a run is reproducible. Same command line as libFuzzer's for these flags; a crash shows as
// a signal (and the sanitizer's report in sanitized builds), an escaped exception as
// std::terminate. scripts/fuzz.sh builds the real libFuzzer targets with clang.

#include <algorithm>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <random>
#include <string>
#include <vector>

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size);

namespace {

std::vector<uint8_t> ReadFile(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

void Mutate(std::vector<uint8_t>* input, const std::vector<std::vector<uint8_t>>& corpus,
            size_t max_len, std::mt19937_64* rng) {
  auto& v = *input;
  auto pick = [&](size_t n) { return n == 0 ? size_t{0} : static_cast<size_t>((*rng)() % n); };
  static constexpr uint8_t kInteresting[] = {0x00, 0x01, 0x7f, 0x80, 0xff, 0x0a, 0x12, 0x08};
  const int steps = 1 + static_cast<int>(pick(4));
  for (int s = 0; s < steps; ++s) {
    switch (pick(7)) {
      case 0:  // flip a bit
        if (!v.empty()) v[pick(v.size())] ^= static_cast<uint8_t>(1u << pick(8));
        break;
      case 1:  // set a byte to an interesting value
        if (!v.empty()) v[pick(v.size())] = kInteresting[pick(sizeof(kInteresting))];
        break;
      case 2:  // insert random bytes
        for (size_t n = 1 + pick(8), at = pick(v.size() + 1); n > 0; --n) {
          v.insert(v.begin() + static_cast<std::ptrdiff_t>(at), static_cast<uint8_t>((*rng)()));
        }
        break;
      case 3:  // erase a chunk
        if (!v.empty()) {
          const size_t at = pick(v.size());
          const size_t n = 1 + pick(std::min<size_t>(16, v.size() - at));
          v.erase(v.begin() + static_cast<std::ptrdiff_t>(at),
                  v.begin() + static_cast<std::ptrdiff_t>(at + n));
        }
        break;
      case 4:  // repeat a chunk
        if (!v.empty()) {
          const size_t at = pick(v.size());
          const size_t n = 1 + pick(std::min<size_t>(64, v.size() - at));
          std::vector<uint8_t> chunk(v.begin() + static_cast<std::ptrdiff_t>(at),
                                     v.begin() + static_cast<std::ptrdiff_t>(at + n));
          v.insert(v.begin() + static_cast<std::ptrdiff_t>(pick(v.size() + 1)), chunk.begin(),
                   chunk.end());
        }
        break;
      case 5:  // splice with another corpus input
        if (!corpus.empty()) {
          const auto& other = corpus[pick(corpus.size())];
          v.resize(pick(v.size() + 1));
          const size_t from = pick(other.size() + 1);
          v.insert(v.end(), other.begin() + static_cast<std::ptrdiff_t>(from), other.end());
        }
        break;
      default:  // overwrite with a random byte
        if (!v.empty()) v[pick(v.size())] = static_cast<uint8_t>((*rng)());
        break;
    }
  }
  if (v.size() > max_len) v.resize(max_len);
}

}  // namespace

int main(int argc, char** argv) {
  long long runs = 1000;
  uint64_t seed = 1;
  size_t max_len = 4096;
  std::vector<std::vector<uint8_t>> corpus;
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    if (arg.rfind("-runs=", 0) == 0) {
      runs = std::atoll(arg.c_str() + 6);
    } else if (arg.rfind("-seed=", 0) == 0) {
      seed = std::strtoull(arg.c_str() + 6, nullptr, 10);
    } else if (arg.rfind("-max_len=", 0) == 0) {
      max_len = std::strtoull(arg.c_str() + 9, nullptr, 10);
    } else if (arg.rfind("-", 0) == 0) {
      // Other libFuzzer flags (-max_total_time, ...) mean nothing here.
    } else if (std::filesystem::is_directory(arg)) {
      for (const auto& e : std::filesystem::directory_iterator(arg)) {
        if (e.is_regular_file()) corpus.push_back(ReadFile(e.path()));
      }
    } else {
      corpus.push_back(ReadFile(arg));
    }
  }
  long long executions = 0;
  for (const auto& input : corpus) {
    LLVMFuzzerTestOneInput(input.data(), input.size());
    ++executions;
  }
  std::mt19937_64 rng(seed);
  std::vector<uint8_t> input;
  for (long long r = 0; r < runs; ++r) {
    input = corpus.empty() ? std::vector<uint8_t>{} : corpus[rng() % corpus.size()];
    Mutate(&input, corpus, max_len, &rng);
    LLVMFuzzerTestOneInput(input.data(), input.size());
    ++executions;
  }
  std::printf("Done %lld runs (%zu corpus inputs, seed %llu), no crash\n", executions,
              corpus.size(), static_cast<unsigned long long>(seed));
  return 0;
}
