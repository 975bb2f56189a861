// The short fuzz pass of the normal build (tests/fuzz/fuzz_target.h): checks that the target accepts each of its
// seeds, replays the files of a regression corpus (reproducers of fixed findings: each must be read or refused
// cleanly), then feeds a fixed number of seeded random mutations of the seeds, byte-level and text-aware (numbers
// made huge, negative or NaN, brackets and quotes, truncation, splicing). Deterministic for --seed; a finding
// prints the mutation's index, which `--only I --save FILE` writes out as a reproducer.
//
//   fuzz_<target> [--mutations N] [--seed S] [--timeout S] [--isolate | --allow-hangs] [--corpus DIR]
//                 [--write-seeds DIR] [--only I --save FILE]
// --isolate reads each input in a child process (a crash or hang is reported with its input's index);
// --allow-hangs also goes on past hangs, counting and listing them (for a target whose library is known to loop
// on some corrupt inputs: docs/reliability.md, "Fuzzing").
// Exit status: 0 clean, 1 an exception other than satsplat::Error (or a refused seed), 3 a hang, 4 a crash (with
// --isolate; without, the crash's own signal).

#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <cctype>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <exception>
#include <filesystem>
#include <fstream>
#include <random>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

#include "../process_temp_dir.h"
#include "fuzz_target.h"

namespace {

namespace fs = std::filesystem;
using satsplat::fuzz::FuzzRead;

// Default count of mutations per run: a few seconds per target on one core (the ctest pass).
constexpr long kDefaultMutations = 3000;
// Seconds one input may take before the pass reports a hang (libFuzzer's -timeout in the clang build).
constexpr unsigned kDefaultTimeoutS = 10;
// Exit codes of an isolated read's child, and of the pass.
constexpr int kChildAccepted = 0, kChildRefused = 10, kChildEscaped = 11;
constexpr int kExitHang = 3, kExitCrash = 4;
// Mutation operators applied to one input.
constexpr int kMaxOpsPerMutation = 4;

// Replacements for a run of digits: the values that break readers (overflow, sign, NaN, empty).
constexpr std::array<std::string_view, 10> kNumberTokens = {
    "1e308", "-1e308", "nan", "-0", "99999999999999999999", "4611686018427387904", "-1", "0", "1e-320", ""};
// Bytes with meaning in the text formats (JSON, TOML, KEY=VALUE).
constexpr std::string_view kSyntaxBytes = "{}[]\",:=#\n\\.-+e0 '";

class Mutator {
 public:
  Mutator(const std::vector<std::string>& seeds, std::uint64_t seed) : seeds_(seeds), rng_(seed) {}

  std::string Next() {
    std::string s = seeds_[Pick(seeds_.size())];
    const int ops = 1 + static_cast<int>(Pick(kMaxOpsPerMutation));
    for (int k = 0; k < ops; ++k) Apply(&s);
    return s;
  }

 private:
  std::size_t Pick(std::size_t n) {
    return n == 0 ? 0 : std::uniform_int_distribution<std::size_t>(0, n - 1)(rng_);
  }

  void Apply(std::string* s) {
    const std::size_t n = s->size();
    switch (Pick(8)) {
      case 0:  // flip one bit
        if (n) (*s)[Pick(n)] ^= static_cast<char>(1u << Pick(8));
        break;
      case 1:  // a syntax byte in place of one
        if (n) (*s)[Pick(n)] = kSyntaxBytes[Pick(kSyntaxBytes.size())];
        break;
      case 2: {  // delete a range
        if (!n) break;
        const std::size_t at = Pick(n);
        s->erase(at, 1 + Pick(std::min<std::size_t>(64, n - at)));
        break;
      }
      case 3: {  // duplicate a range (deep nesting, repeated keys)
        if (!n) break;
        const std::size_t at = Pick(n), len = 1 + Pick(std::min<std::size_t>(256, n - at));
        const std::string part = s->substr(at, len);
        for (std::size_t r = 1 + Pick(8); r > 0; --r) s->insert(at, part);
        break;
      }
      case 4:  // truncate
        s->resize(Pick(n + 1));
        break;
      case 5: {  // a number made extreme
        std::vector<std::size_t> starts;
        for (std::size_t i = 0; i < n; ++i) {
          if (std::isdigit(static_cast<unsigned char>((*s)[i])) &&
              (i == 0 || !std::isdigit(static_cast<unsigned char>((*s)[i - 1]))))
            starts.push_back(i);
        }
        if (starts.empty()) break;
        const std::size_t at = starts[Pick(starts.size())];
        std::size_t end = at;
        while (end < n && (std::isdigit(static_cast<unsigned char>((*s)[end])) || (*s)[end] == '.')) ++end;
        s->replace(at, end - at, kNumberTokens[Pick(kNumberTokens.size())]);
        break;
      }
      case 6: {  // random bytes inserted
        std::string junk(1 + Pick(16), '\0');
        for (char& c : junk) c = static_cast<char>(Pick(256));
        s->insert(Pick(n + 1), junk);
        break;
      }
      default: {  // splice with another seed
        const std::string& o = seeds_[Pick(seeds_.size())];
        *s = s->substr(0, Pick(n + 1)) + o.substr(Pick(o.size() + 1));
        break;
      }
    }
  }

  const std::vector<std::string>& seeds_;
  std::mt19937_64 rng_;
};

// The input being read, for the hang report (set before each read; the alarm handler only writes it).
char g_current[64] = "seed";

void OnAlarm(int) {
  const char msg[] = "fuzz: hang: an input took longer than --timeout: ";
  (void)!::write(2, msg, sizeof msg - 1);
  (void)!::write(2, g_current, std::strlen(g_current));
  (void)!::write(2, "\n", 1);
  std::_Exit(3);
}

[[noreturn]] void Usage(const char* argv0) {
  std::fprintf(stderr,
               "usage: %s [--mutations N] [--seed S] [--timeout S] [--isolate | --allow-hangs] [--corpus DIR] "
               "[--write-seeds DIR] [--only I --save FILE]\n",
               argv0);
  std::exit(2);
}

void WriteFile(const fs::path& path, const std::string& bytes) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  if (!out) {
    std::fprintf(stderr, "%s: cannot write\n", path.c_str());
    std::exit(1);
  }
}

}  // namespace

int main(int argc, char** argv) {
  // The inputs' files (fuzz_common.cc), the isolated children's included, go to a folder removed at the end.
  const satsplat::testing::ProcessTempDir temp;
  long mutations = kDefaultMutations, only = -1;
  unsigned timeout_s = kDefaultTimeoutS;
  bool isolate = false, allow_hangs = false;
  std::uint64_t seed = 1;
  fs::path corpus, write_seeds, save;
  for (int i = 1; i < argc; ++i) {
    const std::string_view a = argv[i];
    if (a == "--isolate") {
      isolate = true;
      continue;
    }
    if (a == "--allow-hangs") {
      isolate = allow_hangs = true;
      continue;
    }
    if (i + 1 >= argc) Usage(argv[0]);
    if (a == "--mutations") {
      mutations = std::atol(argv[++i]);
    } else if (a == "--seed") {
      seed = std::strtoull(argv[++i], nullptr, 10);
    } else if (a == "--corpus") {
      corpus = argv[++i];
    } else if (a == "--write-seeds") {
      write_seeds = argv[++i];
    } else if (a == "--timeout") {
      timeout_s = static_cast<unsigned>(std::atol(argv[++i]));
    } else if (a == "--only") {
      only = std::atol(argv[++i]);
    } else if (a == "--save") {
      save = argv[++i];
    } else {
      Usage(argv[0]);
    }
  }
  const std::string name = fs::path(argv[0]).filename().string();
  std::string current = "seed";
  std::signal(SIGALRM, OnAlarm);
  long hangs = 0;
  std::string hang_list;
  // Each read runs under the alarm; `current` names the input for the reports. With --isolate each read runs in
  // a child process, so that a hang (the alarm kills the child) is counted and the pass goes on.
  auto read = [&](const std::string& what, const std::string& bytes) {
    current = what;
    std::snprintf(g_current, sizeof g_current, "%s", what.c_str());
    if (!isolate) {
      ::alarm(timeout_s);
      const bool ok = FuzzRead(bytes);
      ::alarm(0);
      return ok;
    }
    std::fflush(nullptr);
    const pid_t pid = ::fork();
    if (pid < 0) throw std::runtime_error("fork failed");
    if (pid == 0) {
      std::signal(SIGALRM, SIG_DFL);
      ::alarm(timeout_s);
      try {
        std::_Exit(FuzzRead(bytes) ? kChildAccepted : kChildRefused);
      } catch (const std::exception& e) {
        std::fprintf(stderr, "%s\n", e.what());
        std::fflush(stderr);
        std::_Exit(kChildEscaped);
      }
    }
    int status = 0;
    ::waitpid(pid, &status, 0);
    if (WIFSIGNALED(status) && WTERMSIG(status) == SIGALRM) {
      ++hangs;
      hang_list += (hang_list.empty() ? "" : ", ") + what;
      if (!allow_hangs) {
        std::fprintf(stderr, "fuzz: hang: an input took longer than --timeout: %s\n", what.c_str());
        std::exit(kExitHang);
      }
      return false;
    }
    if (WIFSIGNALED(status)) {
      std::fprintf(stderr, "%s: %s crashed with signal %d\n", name.c_str(), what.c_str(), WTERMSIG(status));
      std::exit(kExitCrash);
    }
    const int code = WIFEXITED(status) ? WEXITSTATUS(status) : kChildEscaped;
    if (code == kChildEscaped) throw std::runtime_error("(message above)");
    return code == kChildAccepted;
  };
  try {
    const std::vector<std::string> seeds = satsplat::fuzz::FuzzSeeds();
    for (std::size_t k = 0; k < seeds.size(); ++k) {
      if (!read("seed " + std::to_string(k), seeds[k])) {
        std::fprintf(stderr, "%s: seed %zu is refused by its own reader\n", name.c_str(), k);
        return 1;
      }
    }
    if (!write_seeds.empty()) {
      fs::create_directories(write_seeds);
      for (std::size_t k = 0; k < seeds.size(); ++k)
        WriteFile(write_seeds / ("seed_" + std::to_string(k)), seeds[k]);
      std::printf("%s: %zu seeds written to %s\n", name.c_str(), seeds.size(), write_seeds.c_str());
      return 0;
    }
    long replayed = 0;
    if (!corpus.empty() && fs::is_directory(corpus)) {
      for (const auto& e : fs::directory_iterator(corpus)) {
        (void)read(e.path().filename().string(), satsplat::fuzz::ReadBytes(e.path()));
        ++replayed;
      }
    }
    Mutator mutator(seeds, seed);
    long accepted = 0;
    for (long i = 0; i < mutations; ++i) {
      const std::string input = mutator.Next();
      if (only >= 0 && i != only) continue;
      if (!save.empty()) WriteFile(save, input);
      accepted += read("mutation " + std::to_string(i), input) ? 1 : 0;
    }
    std::printf(
        "%s: %zu seeds accepted, %ld corpus files replayed, %ld mutations (%ld accepted, the rest refused "
        "cleanly), %ld hang(s)%s%s, seed %llu\n",
        name.c_str(), seeds.size(), replayed, mutations, accepted, hangs, hangs ? ": " : "", hang_list.c_str(),
        static_cast<unsigned long long>(seed));
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr,
                 "%s: %s escaped as a non-satsplat exception: %s (reproduce: --seed %llu --only N --save F)\n",
                 name.c_str(), current.c_str(), e.what(), static_cast<unsigned long long>(seed));
    return 1;
  }
}
