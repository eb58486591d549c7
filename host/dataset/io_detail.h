#pragma once
// Internal helpers shared by the dataset readers and writers (not part of the public API):
// error construction naming a file (and line), tokenising text lines, strict number parsing,
// JSON files in and out.

#include <cstddef>
#include <filesystem>
#include <initializer_list>
#include <string>
#include <string_view>
#include <vector>

#include <nlohmann/json.hpp>

#include "forcefield/error.h"

namespace forcefield::io_detail {

/// Throws Error{code} with "<file>: <what>".
[[noreturn]] void fail(ErrorCode code, const std::filesystem::path& file, const std::string& what);
/// Throws Error{kDataset} with "<file>, line <n>: <what>" (n is 1-based).
[[noreturn]] void fail_line(const std::filesystem::path& file, size_t line, const std::string& what);

/// Throws Error{kDataset} naming `file` unless it is an existing regular file (or a link to one):
/// "file not found", "is a directory, not a file" or "is not a regular file".
void require_regular_file(const std::filesystem::path& file);

/// The whole of a regular file as bytes; Error{kDataset} naming it as require_regular_file does,
/// when it is larger than `max_bytes` (with both sizes) or cannot be read.
std::string read_text_file(const std::filesystem::path& file, size_t max_bytes);

/// `text` for a message: at most 40 bytes (then "..."), control bytes and bytes >= 0x7f as \xNN.
std::string printable(std::string_view text);

/// nlohmann's exception text without its "[json.exception.parse_error.101] " prefix.
std::string json_error_text(const nlohmann::json::exception& e);

/// One non-blank, non-comment line of a text file, as written (without CR LF).
struct TextLine {
  size_t line = 0;   // 1-based line number in the file
  std::string text;  // the whole line; a UTF-8 byte-order mark on line 1 removed
};
/// Reads a TUM-style text file's lines; '#' comment lines (first non-blank character '#') and
/// blank lines are skipped, CR LF accepted, a UTF-8 byte-order mark skipped. Error{kDataset}
/// naming the file when it is missing, not a regular file or unreadable.
std::vector<TextLine> read_lines(const std::filesystem::path& file);

/// One non-blank, non-comment line of a text table, split into fields.
struct TableRow {
  size_t line = 0;                  // 1-based line number in the file
  std::vector<std::string> fields;  // separated by spaces, tabs or commas
};
/// Reads a TUM-style text table: read_lines, each line split into fields.
std::vector<TableRow> read_table(const std::filesystem::path& file);

/// Parses a whole field as a finite double; Error{kDataset} naming file, line and `what` otherwise.
double parse_double(const std::string& field, const std::filesystem::path& file, size_t line, const char* what);

/// Reads and parses a JSON file whose top level must be an object; Error{kDataset} otherwise
/// (a missing file, a syntax error with nlohmann's line/column, a non-object).
nlohmann::json read_json_object(const std::filesystem::path& file);

/// Required / optional members of a JSON object, type-checked; Error{kDataset} naming file and key.
double json_number(const nlohmann::json& obj, const char* key, const std::filesystem::path& file);
int64_t json_integer(const nlohmann::json& obj, const char* key, const std::filesystem::path& file);
/// Throws Error{kDataset} naming the first member of obj whose key is not in `allowed`.
void json_reject_unknown_keys(const nlohmann::json& obj, const std::vector<std::string_view>& allowed,
                              const std::filesystem::path& file);

/// Creates a directory (and parents); Error{kIo} naming it on failure.
void create_directories(const std::filesystem::path& dir);
/// Writes the concatenation of `parts` to a file, replacing it; Error{kIo} naming the file on
/// any failure.
void write_file(const std::filesystem::path& file, std::initializer_list<std::string_view> parts);

}  // namespace forcefield::io_detail
