#pragma once
//! gnuplot figures: strings quoted for its scripts, and gnuplot run without a shell.

#include <filesystem>
#include <string>
#include <string_view>

namespace uslc {

//! text as a gnuplot string expression that gnuplot takes as plain text: the text in single
//! quotes (where gnuplot expands neither backquotes `...` nor backslash escapes, unlike in double
//! quotes), each ' as "'" joined by gnuplot's string concatenation '.', and every control
//! character (newline, carriage return, tab, ...) replaced by a space, since a newline would end
//! the command. "it's" becomes 'it'."'".'s'. A title or label should also be followed by
//! `noenhanced`, so that ^ _ @ & { } in it are not read as enhanced-text markup.
std::string gnuplot_string(std::string_view text);

//! Runs gnuplot on script (given on its stdin, never through a shell) with working folder
//! `folder`, so the script names its files relative to it. Throws std::runtime_error naming
//! `what` with gnuplot's message (or a hint to install it).
void run_gnuplot(const std::filesystem::path& folder, const std::string& script,
                 std::string_view what);

}  // namespace uslc
