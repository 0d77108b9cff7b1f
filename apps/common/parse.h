// Shared by the apps' main(): CLI11 parsing with the project's exit codes and error line.
// Header only (apps/common has no sources, so it builds no program of its own).
#pragma once

#include <CLI/CLI.hpp>

#include <cstdio>
#include <optional>
#include <string>
#include <string_view>

#include "meshmosaic/core/cli.h"
#include "meshmosaic/mesh/io.h"

namespace mm {

// Parses the command line. Returns the exit code when the program must stop here (--help,
// --version: 0; a parse error: the usage error line, exit code 1), nothing when it goes on.
inline std::optional<int> parse_command_line(CLI::App& app, int argc, char** argv, std::string_view tool) {
  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForAllHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForVersion& e) {
    return app.exit(e);
  } catch (const CLI::Success&) {
    return 0;
  } catch (const CLI::ParseError& e) {
    return report_error(tool, usage_error(std::string(e.what()) + " (see --help)"));
  }
  return std::nullopt;
}

// --formats: prints the mesh formats, one "EXTENSION  NAME" line each, and exits 0.
inline void add_formats_flag(CLI::App& app) {
  app.add_flag_callback(
      "--formats",
      [] {
        for (const MeshFormatInfo& f : mesh_formats())
          std::printf("%.*s  %.*s\n", static_cast<int>(f.extension.size()), f.extension.data(),
                      static_cast<int>(f.name.size()), f.name.data());
        throw CLI::Success();
      },
      "list the mesh formats read and written, and exit");
}

// "x" / "y" / "z" -> 0 / 1 / 2, for --up.
inline Result<int> parse_up_axis(const std::string& text) {
  if (text == "x") return 0;
  if (text == "y") return 1;
  if (text == "z") return 2;
  return usage_error("--up must be x, y or z, not '" + text + "'");
}

}  // namespace mm
