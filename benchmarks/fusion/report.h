#pragma once
// The report of bench_fusion: bench.json (every figure; built up by main.cpp, its run-wide part
// here) and bench.md (the tables, written from a bench.json alone so --render-from can redo it).
#include <filesystem>
#include <string>

#include "common.h"
#include "options.h"

namespace bench_fusion {

// bench.json's run-wide part: schema, date, command line, git, machine, threads, libraries,
// options and the workload (the device, limits and cases are added by the run).
json describe_run(const Options& o, int threads);

// bench.md from a bench.json.
std::string write_markdown(const json& r);

// The conventions each peer was mapped to (bench.md's last section; docs/bench.md carries it).
extern const char* const kConventionsMarkdown;

// Writes bench.json and bench.md into out_dir (which exists); throws ff::Error (kIo) on failure.
void write_report(const json& r, const std::filesystem::path& out_dir);

// --render-from: bench.md from a bench.json (the tables and text of this build, the figures of
// that run).
int render_only(const Options& o);

}  // namespace bench_fusion
